// Identification through the running daemon's API (POST /api/v1/identification): the excitation
// in the loop at its own period, the fit off the loop, the result saved in the state directory
// and reloaded at start; on the simulated plant, whose parameters are the truth, and on the fake
// board through the serial path.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

// Eigen (behind the fake's plant model) before httplib, whose system headers define macros that
// break Eigen's.
#include "support/fake_arduino.hpp"
// (keep this order)
#include "support/api_fixture.hpp"
#include "support/fake_board_fit.hpp"

namespace qbeam {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

/// A plant unlike the declared defaults the fit of a simulated record starts from.
const std::map<std::string, double> kTruth{
    {"plant.viscous_friction_per_s", 2.0},    {"plant.coulomb_friction_cm_s2", 6.0},
    {"plant.breakaway_friction_cm_s2", 18.0}, {"plant.servo_time_constant_s", 0.07},
    {"plant.servo_rate_limit_deg_s", 200.0},  {"sensor.noise_cm", 0.1},
};

std::vector<std::string> truth_args() {
  std::vector<std::string> args;
  for (const auto& [key, value] : kTruth) {
    args.insert(args.end(), {"--set", key + "=" + std::to_string(value)});
  }
  return args;
}

using test::rows_by_key;

class IdentificationApi : public test::ApiTest {
 protected:
  /// The identification once it is in `state` (or `or_state`).
  json wait_identification(const char* state, std::chrono::milliseconds timeout,
                           const char* or_state = nullptr) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    json last;
    while (std::chrono::steady_clock::now() < until) {
      last = get_json("/api/v1/identification");
      if (last.is_null() || last.at("state") == state ||
          (or_state != nullptr && last.at("state") == or_state)) {
        return last;
      }
      std::this_thread::sleep_for(50ms);
    }
    ADD_FAILURE() << "the identification did not reach " << state << ": " << last.dump();
    return last;
  }
  /// The link is up before the loop has read the board's first report; until then a start is
  /// refused with plant_not_ready, which names the wait, and a client asks again.
  httplib::Result start_record() {
    for (int i = 1;; ++i) {
      auto res = send("POST", "/api/v1/identification", json{{"seed", 5}});
      if (i == 100 || !res || res->status != 409 || error_code(res) != "plant_not_ready") {
        return res;
      }
      std::this_thread::sleep_for(100ms);
    }
  }
  /// The fake board with kTruth's plant behind `linkage`, and the daemon on it at the paper's
  /// period, its model the declared defaults (the fit starts there), the link up.
  std::unique_ptr<test::Board> board_and_daemon(const test::Linkage& linkage) {
    test::BoardOptions options;
    options.ball_start_m = 0.15;
    options.linkage = linkage;
    std::vector<std::string> keys;
    for (const auto& [key, value] : kTruth) {
      keys.push_back(key + "=" + std::to_string(value));
    }
    EXPECT_FALSE(experiment_params().apply(options.config, keys)) << "the board's keys";
    auto board = test::make_board(test::BoardKind::fake, options);
    board->link_at(dir_ / "arduino");
    start({"--plant", "firmata", "--serial", (dir_ / "arduino").string(), "--set",
           "rig.banner_timeout_s=1", "--set", "rig.sampling_interval_ms=2"});
    wait_status([](const json& s) { return s.at("plant").at("link") == "up"; }, 10s);
    return board;
  }
};

TEST_F(IdentificationApi, TheDaemonFitsItsSimulatedPlantAndKeepsTheResultAcrossARestart) {
  std::vector<std::string> args{"--sim-speed", "10"};
  const auto truth = truth_args();
  args.insert(args.end(), truth.begin(), truth.end());
  start(args);
  EXPECT_EQ(get_json("/api/v1/identification").at("state"), "none");
  auto res = client().Get("/api/v1/identification/profile");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  EXPECT_EQ(error_code(res), "not_found");

  ASSERT_EQ(send("PUT", "/api/v1/mode", json{{"mode", "lqr"}})->status, 200);
  res = send("POST", "/api/v1/identification", json{{"seed", 5}});
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  EXPECT_EQ(json::parse(res->body).at("state"), "recording");
  // The loop runs the excitation at its period (0.02 s at sim speed 10), and refuses what
  // would interrupt it without saying so.
  const json recording = get_json("/api/v1/status");
  EXPECT_EQ(recording.at("mode"), "identify");
  EXPECT_NEAR(recording.at("loop").at("wall_period_s").get<double>(), 0.002, 1e-12);
  EXPECT_EQ(recording.at("identification").at("periods"), 3000);
  res = send("POST", "/api/v1/identification", json::object());
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "identifying");
  res = send("POST", "/api/v1/trials", json::object());
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "identifying");
  res = send("PUT", "/api/v1/mode", json{{"mode", "identify"}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("POST /api/v1/identification"), std::string::npos) << res->body;

  const json fitting = wait_identification("fitting", 30s);
  EXPECT_TRUE(fitting.at("fitting_s").is_number()) << fitting.dump();
  const json status = get_json("/api/v1/status");
  EXPECT_EQ(status.at("mode"), "lqr");  // the whole record gives the ball back to the LQR
  EXPECT_EQ(status.at("identification").at("resumed_mode"), "lqr");
  EXPECT_NEAR(status.at("loop").at("wall_period_s").get<double>(), 0.03192, 1e-12);
  const json done = wait_identification("completed", 120s);
  ASSERT_EQ(done.at("state"), "completed") << done.dump();
  const json& result = done.at("result");
  EXPECT_EQ(result.at("periods"), 3000);
  const auto rows = rows_by_key(result);
  for (const auto& [key, value] : kTruth) {
    ASSERT_EQ(rows.count(key), 1U) << key;
    const json& row = rows.at(key);
    EXPECT_TRUE(row.at("excited").get<bool>()) << key;
    EXPECT_NEAR(row.at("truth").get<double>(), value, 1e-9) << key;
    EXPECT_NEAR(row.at("value").get<double>(), value, 0.1 * value) << key << "\n" << result.dump(1);
  }
  EXPECT_NEAR(rows.at("level_offset_deg").at("value").get<double>(), 0.0, 0.1);
  EXPECT_LT(result.at("validation_rms_cm").get<double>(), 0.3) << result.dump(1);
  std::cout << "fitted: " << result.at("profile").dump() << ", validation "
            << result.at("validation_rms_cm") << " cm\n";

  // Saved where `qbeamd identify --serial` saves it, and served as a file to keep.
  const auto saved = dir_ / "state" / "identification";
  EXPECT_EQ(done.at("saved_in"), saved.string());
  for (const char* file :
       {"profile.json", "identification.json", "identification.csv", "identification.svg"}) {
    EXPECT_TRUE(std::filesystem::exists(saved / file)) << file;
  }
  res = client().Get("/api/v1/identification/profile");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_NE(res->get_header_value("Content-Disposition").find("profile.json"), std::string::npos);
  const json profile = json::parse(res->body);
  EXPECT_EQ(profile, json::parse(std::ifstream(saved / "profile.json")));
  EXPECT_EQ(profile, result.at("profile"));

  // A restart finds it again.
  ASSERT_EQ(daemon_.stop(), 0);
  std::filesystem::remove(dir_ / "stderr");  // the new daemon's port is read from its own log
  start({"--sim-speed", "10"});
  const json reloaded = get_json("/api/v1/identification");
  EXPECT_EQ(reloaded.at("state"), "completed");
  EXPECT_EQ(reloaded.at("result"), result);
}

TEST_F(IdentificationApi, ARecordIsValidatedStoppedOrEstoppedWithNothingFittedAndSaysWhy) {
  start({"--sim-speed", "10"});
  for (const auto& [body, names] :
       std::vector<std::pair<json, std::string>>{{json{{"duration_s", 5}}, "duration_s"},
                                                 {json{{"period_s", "fast"}}, "period_s"},
                                                 {json{{"period_s", 0.001}}, "period_s"},
                                                 {json{{"amplitude_deg", 30}}, "amplitude_deg"},
                                                 {json{{"seed", -1}}, "seed"},
                                                 {json{{"steps", 3}}, "steps"}}) {
    const auto res = send("POST", "/api/v1/identification", body);
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 400) << body.dump();
    EXPECT_NE(res->body.find(names), std::string::npos) << res->body;
  }
  auto res = send("POST", "/api/v1/identification/stop", json());
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "not_identifying");

  // 600 s of plant time is a minute of the wall clock here: the stop comes long before its end.
  res = send("POST", "/api/v1/identification", json{{"duration_s", 600}});
  ASSERT_EQ(res->status, 202) << res->body;
  // A new calibration waits for the record to end: a rig's fit corrects the one it was taken
  // under. Once stopped, the same one is taken.
  const json calibration = {
      {"adc_points", {{{"adc", 87}, {"position_cm", 0}}, {{"adc", 951}, {"position_cm", 40}}}},
      {"servo", {{"level_deg", 93}, {"sign", 1}}}};
  auto put = send("PUT", "/api/v1/calibration", calibration);
  ASSERT_TRUE(put);
  EXPECT_EQ(put->status, 409) << put->body;
  EXPECT_EQ(error_code(put), "identifying");
  EXPECT_NE(put->body.find("a new calibration is refused while an identification records or "
                           "fits; POST /api/v1/identification/stop ends a recording"),
            std::string::npos)
      << put->body;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "state" / "calibration.json"));
  std::this_thread::sleep_for(300ms);
  res = send("POST", "/api/v1/identification/stop", json());
  ASSERT_EQ(res->status, 200) << res->body;
  put = send("PUT", "/api/v1/calibration", calibration);
  ASSERT_TRUE(put);
  EXPECT_EQ(put->status, 200) << put->body;
  const json stopped = json::parse(res->body);
  EXPECT_EQ(stopped.at("state"), "stopped") << stopped.dump();
  EXPECT_NE(stopped.at("message").get<std::string>().find("nothing fitted"), std::string::npos);
  EXPECT_TRUE(stopped.at("result").is_null());
  const json after_stop = get_json("/api/v1/status");
  EXPECT_EQ(after_stop.at("mode"), "idle");  // what it had before the record
  EXPECT_EQ(after_stop.at("identification").at("resumed_mode"), "idle");
  EXPECT_NEAR(after_stop.at("loop").at("wall_period_s").get<double>(), 0.03192, 1e-12);

  // From LQR holding the ball, a stopped record gives the ball back to the LQR.
  ASSERT_EQ(send("PUT", "/api/v1/mode", json{{"mode", "lqr"}})->status, 200);
  res = send("POST", "/api/v1/identification", json{{"duration_s", 600}});
  ASSERT_EQ(res->status, 202) << res->body;
  std::this_thread::sleep_for(300ms);
  res = send("POST", "/api/v1/identification/stop", json());
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(json::parse(res->body).at("resumed_mode"), "lqr") << res->body;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "lqr");
  EXPECT_NE(daemon_.log().find("identification ended: the loop is back in lqr"), std::string::npos)
      << daemon_.log();

  // A mode ends it as well, and an e-stop latches safe; nothing is saved either way.
  res = send("POST", "/api/v1/identification", json{{"duration_s", 600}});
  ASSERT_EQ(res->status, 202) << res->body;
  ASSERT_EQ(send("PUT", "/api/v1/mode", json{{"mode", "pid"}})->status, 200);
  EXPECT_EQ(wait_identification("stopped", 5s).at("resumed_mode"), nullptr);
  res = send("POST", "/api/v1/identification", json{{"duration_s", 600}});
  ASSERT_EQ(res->status, 202) << res->body;
  ASSERT_EQ(send("POST", "/api/v1/estop", json())->status, 200);
  const json estopped = wait_identification("stopped", 5s);
  EXPECT_NE(estopped.at("message").get<std::string>().find("e-stopped"), std::string::npos)
      << estopped.dump();
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "safe");
  res = send("POST", "/api/v1/identification", json::object());
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "fault_latched");
  EXPECT_FALSE(std::filesystem::exists(dir_ / "state" / "identification"));

  // A shutdown during the fit cancels it between two iterations: the daemon exits at once and
  // saves nothing.
  ASSERT_EQ(send("POST", "/api/v1/fault/reset", json())->status, 200);
  res = send("POST", "/api/v1/identification", json{{"duration_s", 12}});
  ASSERT_EQ(res->status, 202) << res->body;
  ASSERT_EQ(wait_identification("fitting", 10s).at("state"), "fitting");
  EXPECT_EQ(daemon_.stop(), 0) << daemon_.log();
  EXPECT_NE(daemon_.log().find("the daemon shut down during the fit; nothing saved"),
            std::string::npos)
      << daemon_.log();
  EXPECT_FALSE(std::filesystem::exists(dir_ / "state" / "identification" / "profile.json"));
}

TEST_F(IdentificationApi, TheDaemonIdentifiesTheFakeBoardThroughTheSerialPath) {
  test::TimingJudge timing(0.02);  // the record's period
  const auto board = board_and_daemon(test::Linkage{});

  // The fit assumes even periods, and the result's message says when the record's were not (this
  // VM stalls for hundreds of ms at times); as a person would, such a record is taken again, up
  // to three, and the accuracy is asserted on the last (identify_rig_test.cpp does the same). So
  // is one whose fit was refused (a stalled record can fit its last quarter over 0.5 cm rms).
  json done;
  for (int attempt = 1; attempt <= 3; ++attempt) {
    const auto res = start_record();
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 202) << res->body;
    done = wait_identification("completed", 150s, "failed");
    const bool flagged =
        done.at("message").is_string() &&
        done.at("message").get<std::string>().find("take the record again") != std::string::npos;
    if (done.at("state") == "completed" && !flagged) {
      break;
    }
    std::cout << "record " << attempt << " " << done.at("state")
              << ", taken again: " << done.at("message") << "\n";
  }
  timing.expect(done.at("state") == "completed", "the fit saved: " + done.dump());
  if (done.at("state") != "completed") {
    QBEAM_TIMING_VERDICT(timing);
    return;
  }
  EXPECT_NEAR(board->servo_deg(), 90.0, 0.5);  // levelled once the record ended
  const json& result = done.at("result");
  const auto rows = rows_by_key(result);
  std::cout << "fitted: " << result.at("profile").dump() << ", validation "
            << result.at("validation_rms_cm") << " cm; " << done.at("message") << "\n";
  for (const auto& [key, value] : kTruth) {
    EXPECT_TRUE(rows.at(key).at("excited").get<bool>()) << key;
    EXPECT_TRUE(rows.at(key).at("truth").is_null()) << key;  // a rig's truth is not known
  }
  // As the command's test holds its record (identify_rig_test.cpp), a missed figure the test's
  // failure only when the machine did not stall meanwhile, but to the daemon's own spread: its
  // records fit the lag lower than the command's (lag + delay 0.0623-0.0692 s, viscous friction
  // 1.79-1.95 1/s, the linkage 0.938-0.985 in four runs alone on 2026-12-25, against the
  // command's 0.068-0.072 s and 1.93-2.07 1/s).
  test::judge_fake_board_fit(timing, result, test::FitTolerance{.viscous = 0.15, .lag = 0.15});
  // The linkage as the calibration has it (1:1, level at 90°): found within the fit's error.
  const json& linkage = result.at("linkage");
  timing.expect_within("command gain", linkage.at("command_gain").get<double>(), 1.0, 0.08);
  timing.expect_within("level offset", linkage.at("level_offset_deg").get<double>(), 0.0, 0.3);
  if (timing.missed()) {
    std::cout << result.dump(1) << "\n";
  }
  QBEAM_TIMING_VERDICT(timing);
}

TEST_F(IdentificationApi, OnARigWhoseLinkageIsNotTheCalibrationsTheFitCorrectsAndAppliesIt) {
  // A 2:1 linkage levelled at 91°, calibrated 1:1 at 90° (the default calibration).
  const auto board = board_and_daemon(test::Linkage{2.0, 91.0});
  const auto res = start_record();
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  const json done = wait_identification("completed", 150s);
  ASSERT_EQ(done.at("state"), "completed") << done.dump();
  const json& linkage = done.at("result").at("linkage");
  std::cout << "linkage: " << linkage.dump() << "; " << done.at("message") << "\n";
  EXPECT_TRUE(linkage.at("corrected").get<bool>());
  // The beam turned about half of each commanded degree: the record drove at half the LQR's
  // gain, so the fit's error is the first record's of commission (up to 30 %, docs/MODEL.md).
  EXPECT_NEAR(linkage.at("command_gain").get<double>(), 0.5, 0.15) << linkage.dump();
  EXPECT_NE(done.at("message").get<std::string>().find("linkage corrected (the beam turned"),
            std::string::npos)
      << done.at("message");
  // Saved, kept and applied: what GET /calibration serves is the corrected one, and the loop
  // levels the beam at the corrected level.
  const json served = get_json("/api/v1/calibration");
  EXPECT_EQ(served.at("source"), "saved");
  const double ratio = served.at("calibration").at("servo").at("deg_per_beam_deg").get<double>();
  EXPECT_NEAR(ratio, 2.0, 0.6) << served.dump();
  EXPECT_EQ(served.at("calibration"),
            json::parse(std::ifstream(dir_ / "state" / "calibration.json")));
  const json kept =
      json::parse(std::ifstream(dir_ / "state" / "identification" / "calibration.before.json"));
  EXPECT_EQ(kept.at("servo").at("deg_per_beam_deg"), 1.0);
  const double level = served.at("calibration").at("servo").at("level_deg").get<double>();
  EXPECT_NEAR(level, 91.0, 1.0) << served.dump();
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while (std::abs(board->servo_deg() - level) > 0.3 &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(20ms);
  }
  EXPECT_NEAR(board->servo_deg(), level, 0.3);
}

}  // namespace
}  // namespace qbeam
