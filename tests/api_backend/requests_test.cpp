// Request bodies parsed into typed requests before any handler decides: every field checked for
// its type and range, the message naming the field.
#include "api_backend/requests.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "qbeam/api/backend.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;

BallBeamParams beam() {
  BallBeamParams p;  // a 40 cm beam, ±20°
  return p;
}

/// The 400's code and message for `body`, or "parsed" when it parses.
std::string refusal(const json& body) {
  try {
    (void)parse_mode_request(body, beam());
    return "parsed";
  } catch (const api::ApiError& e) {
    EXPECT_EQ(e.status(), 400) << body.dump();
    return e.code() + ": " + e.what();
  }
}

TEST(ModeRequest, ParsesEveryFieldInTheApisUnits) {
  const ModeRequest pid = parse_mode_request(
      json{{"mode", "pid"}, {"setpoint_cm", 25.5}, {"stop_learning", true}}, beam());
  EXPECT_EQ(pid.mode, Mode::kPid);
  EXPECT_DOUBLE_EQ(pid.setpoint_cm.value(), 25.5);
  EXPECT_FALSE(pid.angle_deg.has_value());
  EXPECT_TRUE(pid.stop_learning);
  EXPECT_FALSE(pid.accept_failed_gate);

  const ModeRequest manual =
      parse_mode_request(json{{"mode", "manual"}, {"angle_deg", -20}}, beam());
  EXPECT_EQ(manual.mode, Mode::kManual);
  EXPECT_DOUBLE_EQ(manual.angle_deg.value(), -20.0);

  const ModeRequest network =
      parse_mode_request(json{{"mode", "network"}, {"accept_failed_gate", true}}, beam());
  EXPECT_TRUE(network.accept_failed_gate);
  EXPECT_FALSE(network.setpoint_cm.has_value());
}

TEST(ModeRequest, RefusesBadInputNamingTheField) {
  EXPECT_EQ(refusal(json::array()), "invalid_body: the body must be a JSON object");
  EXPECT_EQ(refusal(json{{"mode", "pid"}, {"speed", 1}}),
            "unknown_field: speed: not a field of this request (fields: mode, setpoint_cm, "
            "angle_deg, stop_learning, accept_failed_gate)");
  EXPECT_EQ(refusal(json::object()),
            "invalid_field: mode: required, one of idle, learn, tabular, network, pid, lqr, "
            "manual, safe");
  EXPECT_EQ(refusal(json{{"mode", "fly"}}),
            "invalid_field: mode: 'fly' is not one of idle, learn, tabular, network, pid, lqr, "
            "manual, safe");
  EXPECT_EQ(refusal(json{{"mode", "identify"}}),
            "invalid_field: mode: identify is entered by POST /api/v1/identification, not PUT "
            "/mode");
  EXPECT_EQ(refusal(json{{"mode", "network"}, {"setpoint_cm", 20}}).substr(0, 40),
            "invalid_field: setpoint_cm: only for pid");
  EXPECT_EQ(refusal(json{{"mode", "lqr"}, {"setpoint_cm", 40.5}}),
            "invalid_field: setpoint_cm: expected a number from 0 to 40");
  EXPECT_EQ(refusal(json{{"mode", "pid"}, {"setpoint_cm", "20"}}),
            "invalid_field: setpoint_cm: expected a number from 0 to 40");
  EXPECT_EQ(refusal(json{{"mode", "pid"}, {"angle_deg", 1}}),
            "invalid_field: angle_deg: only for manual");
  EXPECT_EQ(refusal(json{{"mode", "manual"}, {"angle_deg", 21}}),
            "invalid_field: angle_deg: expected a number from -20 to 20");
  EXPECT_EQ(refusal(json{{"mode", "lqr"}, {"stop_learning", 1}}),
            "invalid_field: stop_learning: expected true or false (true: end the running "
            "session)");
  EXPECT_EQ(refusal(json{{"mode", "tabular"}, {"accept_failed_gate", "yes"}}),
            "invalid_field: accept_failed_gate: expected true or false (true: drive with a "
            "controller that failed the gate)");
  // Checked before anything is decided: an e-stop by PUT /mode with a bad field is a 400 too
  // (POST /api/v1/estop takes no body at all).
  EXPECT_EQ(refusal(json{{"mode", "safe"}, {"stop_learning", "now"}}).substr(0, 28),
            "invalid_field: stop_learning");
}

TEST(SessionRequest, ParsesAndRefusesAsTheTrialsEndpointDoes) {
  const SessionRequest r = parse_session_request(json{{"trials", 5}, {"seed", 3}});
  EXPECT_EQ(r.trials, 5);
  EXPECT_EQ(r.seed, 3U);
  EXPECT_TRUE(r.save);
  EXPECT_THROW((void)parse_session_request(json{{"trials", 0}}), api::ApiError);
  EXPECT_THROW((void)parse_session_request(json{{"save", "no"}}), api::ApiError);
}

}  // namespace
}  // namespace qbeam::daemon
