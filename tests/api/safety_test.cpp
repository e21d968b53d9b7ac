// What a person meets in the first hour with a rig, through the real daemon's API: commands
// without a body answered at once, an answer only once the loop has applied the request, and
// nothing learned lost when the daemon is killed right after a session ends.
#include <gtest/gtest.h>

#include <chrono>
#include <nlohmann/json.hpp>

#include "support/api_fixture.hpp"

namespace qbeam {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

class Safety : public test::ApiTest {
 protected:
  /// `method path` as `curl -X METHOD URL` sends it: no Content-Length, no Transfer-Encoding.
  /// The status line's code and the body; `took` how long the answer took.
  std::pair<int, json> bodyless(const std::string& method, const std::string& path,
                                Clock::duration& took) const {
    const auto started = Clock::now();
    const std::string reply =
        raw_request(method + " " + path +
                    " HTTP/1.1\r\nHost: 127.0.0.1\r\nUser-Agent: curl/7.88.1\r\nAccept: */*\r\n"
                    "Connection: close\r\n\r\n");
    took = Clock::now() - started;
    const auto space = reply.find(' ');
    const auto body_at = reply.find("\r\n\r\n");
    if (space == std::string::npos || body_at == std::string::npos) {
      return {0, json(reply)};
    }
    return {std::stoi(reply.substr(space + 1, 3)),
            json::parse(reply.substr(body_at + 4), nullptr, false)};
  }

  /// A session of one 20-iteration trial: too little learning for its controllers to pass the
  /// gate.
  void learn_too_little() {
    const auto res =
        send("POST", "/api/v1/trials", json{{"trials", 1}, {"max_iterations", 20}, {"seed", 3}});
    ASSERT_EQ(res->status, 202) << res->body;
  }
};

TEST_F(Safety, CommandsWithoutABodyAreAnsweredAtOnce) {
  start();
  struct Case {
    const char* method;
    const char* path;
    int status;
    const char* code;  ///< the error's, or nullptr for a 200
  };
  // In the order a person types them from docs/API.md.
  const std::array<Case, 7> cases{{
      {"POST", "/api/v1/estop", 200, nullptr},
      {"POST", "/api/v1/fault/reset", 200, nullptr},
      {"POST", "/api/v1/trials/stop", 409, "not_learning"},
      {"POST", "/api/v1/network/train", 409, "nothing_learned"},
      {"DELETE", "/api/v1/q", 200, nullptr},
      {"PUT", "/api/v1/mode", 400, "body_required"},
      {"POST", "/api/v1/no/such/route", 404, "not_found"},
  }};
  for (const auto& c : cases) {
    Clock::duration took{};
    const auto [status, body] = bodyless(c.method, c.path, took);
    EXPECT_EQ(status, c.status) << c.method << " " << c.path << ": " << body.dump();
    EXPECT_LT(took, 1s) << c.method << " " << c.path;
    if (c.code != nullptr) {
      ASSERT_TRUE(body.is_object()) << c.path;
      EXPECT_EQ(body.at("error").at("code"), c.code) << c.path;
    }
    if (std::string_view(c.path) == "/api/v1/estop") {
      EXPECT_EQ(body.at("mode"), "safe");
      EXPECT_EQ(get_json("/api/v1/status").at("mode"), "safe");  // and the loop is in it
    }
  }
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");  // reset without a body, too
}

TEST_F(Safety, ATokenStillGuardsAResetWithoutABodyButNotTheEstop) {
  start({}, {"QBEAM_API_TOKEN=s3cret"});
  Clock::duration took{};
  const auto [estop_status, estop_body] = bodyless("POST", "/api/v1/estop", took);
  EXPECT_EQ(estop_status, 200) << estop_body.dump();  // a stop only makes the rig safer
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "safe");
  const auto [status, body] = bodyless("POST", "/api/v1/fault/reset", took);
  EXPECT_EQ(status, 401) << body.dump();
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "safe");
}

TEST_F(Safety, AModeAnswersOnlyOnceItsValuesHold) {
  // At the paper's period a command waits up to 0.32 s for the loop: a status read right after
  // the answer must show the new value, not the old one.
  start();
  for (int i = 0; i < 6; ++i) {
    const double angle = i % 2 == 0 ? 5.0 : -7.5;
    auto res = send("PUT", "/api/v1/mode", json{{"mode", "manual"}, {"angle_deg", angle}});
    ASSERT_EQ(res->status, 200) << res->body;
    const json st = get_json("/api/v1/status");
    EXPECT_EQ(st.at("mode"), "manual");
    EXPECT_NEAR(st.at("manual_angle_deg").get<double>(), angle, 1e-9) << i;
  }
  for (int i = 0; i < 4; ++i) {
    const double setpoint = i % 2 == 0 ? 12.0 : 27.0;
    auto res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}, {"setpoint_cm", setpoint}});
    ASSERT_EQ(res->status, 200) << res->body;
    EXPECT_NEAR(get_json("/api/v1/status").at("setpoint_cm").get<double>(), setpoint, 1e-9) << i;
  }
}

TEST_F(Safety, AStoppedOrFaultedSessionIsOnDiskBeforeTheAnswer) {
  // SIGKILL right after the answer to a stop (and to an e-stop during learning): the restarted
  // daemon has every update the stopped one had.
  for (const char* how : {"/api/v1/trials/stop", "/api/v1/estop"}) {
    start({"--sim-speed", "100"});
    ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 50}, {"seed", 4}})->status, 202);
    wait_status([](const json& s) { return s.at("loop").at("q_updates").get<int>() > 30; }, 20s);
    auto res = send("POST", how, nullptr);
    ASSERT_EQ(res->status, 200) << how << ": " << res->body;
    const json q = get_json("/api/v1/q");
    const json sessions = get_json("/api/v1/trials").at("sessions");
    daemon_.kill_hard();

    std::filesystem::remove(dir_ / "stderr");  // the next daemon's port line, not this one's
    start();
    const json restored = get_json("/api/v1/q");
    EXPECT_EQ(test::total_visits(restored), test::total_visits(q)) << how;
    EXPECT_EQ(restored.at("values"), q.at("values")) << how;
    const json after = get_json("/api/v1/trials").at("sessions");
    ASSERT_EQ(after.size(), sessions.size()) << how;
    EXPECT_EQ(after.back().at("state"), "stopped") << how;
    EXPECT_EQ(after.back().at("ended_trials"), sessions.back().at("ended_trials")) << how;
    EXPECT_EQ(daemon_.stop(), 0);
    std::filesystem::remove_all(dir_ / "state");
    std::filesystem::remove(dir_ / "stderr");
  }
}

TEST_F(Safety, ALearnedControllerThatFailsTheGateDoesNotDriveAndStatusSaysWhy) {
  // One trial of 20 iterations learns next to nothing: the network it fits cannot bring the ball
  // in from every start, so the session's end switches to the fallback (LQR), not to the
  // network (serve.after_learning).
  start({"--sim-speed", "200"});
  ASSERT_NO_FATAL_FAILURE(learn_too_little());
  const json done = wait_status(
      [](const json& s) {
        return s.at("learning").at("session").at("state") == "completed" &&
               !s.at("learning").at("gate").is_null();
      },
      30s);
  const json gate = done.at("learning").at("gate");
  EXPECT_EQ(gate.at("wanted"), "network") << gate.dump();
  EXPECT_EQ(gate.at("chosen"), "lqr") << gate.dump();
  EXPECT_TRUE(gate.at("held_by_fallback").get<bool>());
  ASSERT_EQ(gate.at("tests").size(), 2U);
  const json network = gate.at("tests").at(1);
  EXPECT_EQ(network.at("controller"), "network");
  EXPECT_FALSE(network.at("passed").get<bool>());
  EXPECT_EQ(network.at("starts"), 6);
  EXPECT_FALSE(network.at("failed_starts_cm").empty());
  EXPECT_EQ(wait_status([](const json& s) { return s.at("mode") == "lqr"; }, 5s).at("mode"), "lqr");
  EXPECT_NE(daemon_.log().find("gate: tabular"), std::string::npos) << daemon_.log();
  EXPECT_NE(daemon_.log().find("network is not switched to; lqr holds the ball"), std::string::npos)
      << daemon_.log();
  auto metrics = client().Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("qbeam_gate_passed{controller=\"network\"} 0"), std::string::npos);
  EXPECT_NE(metrics->body.find("qbeam_gate_fallback 1"), std::string::npos);

  // It can still be chosen, by a client that says it knows.
  auto res = send("PUT", "/api/v1/mode", json{{"mode", "network"}});
  ASSERT_EQ(res->status, 409) << res->body;
  EXPECT_EQ(error_code(res), "gate_failed");
  res = send("PUT", "/api/v1/mode", json{{"mode", "network"}, {"accept_failed_gate", "yes"}});
  EXPECT_EQ(res->status, 400) << res->body;
  res = send("PUT", "/api/v1/mode", json{{"mode", "network"}, {"accept_failed_gate", true}});
  EXPECT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "network");
}

TEST_F(Safety, WithTheGateOffTheSessionsEndSwitchesToAfterLearning) {
  start({"--sim-speed", "200", "--set", "serve.gate=false"});
  ASSERT_NO_FATAL_FAILURE(learn_too_little());
  const json done = wait_status(
      [](const json& s) {
        return s.at("learning").at("session").at("state") == "completed" &&
               s.at("mode") == "network";
      },
      30s);
  EXPECT_TRUE(done.at("learning").at("gate").is_null()) << done.dump();
}

TEST_F(Safety, HealthIsWhatAMonitorAlertsOnAndStatusSaysWhatTheDaemonCouldNotGet) {
  start();
  auto res = client().Get("/api/v1/health");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(json::parse(res->body), json({{"ok", true}, {"problems", json::array()}}));
  // A latched fault: 503, naming it, while /status still answers 200.
  ASSERT_EQ(send("POST", "/api/v1/estop", nullptr)->status, 200);
  res = client().Get("/api/v1/health");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 503) << res->body;
  const json health = json::parse(res->body);
  EXPECT_FALSE(health.at("ok").get<bool>());
  ASSERT_EQ(health.at("problems").size(), 1U) << res->body;
  EXPECT_NE(health.at("problems").at(0).get<std::string>().find("a fault is latched (estop)"),
            std::string::npos)
      << res->body;
  EXPECT_EQ(client().Get("/api/v1/status")->status, 200);
  ASSERT_EQ(send("POST", "/api/v1/fault/reset", nullptr)->status, 200);
  EXPECT_EQ(client().Get("/api/v1/health")->status, 200);

  // What the daemon asked the kernel for and whether it got it, in status and metrics.
  const json loop = get_json("/api/v1/status").at("loop");
  EXPECT_TRUE(loop.at("memory_locked").is_boolean());
  EXPECT_EQ(loop.at("memory_locked").get<bool>(), loop.at("memory_lock_error").is_null());
  EXPECT_TRUE(loop.at("realtime").is_boolean());
  const auto metrics = client().Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("\nqbeam_memory_locked "), std::string::npos);
  EXPECT_NE(metrics->body.find("\nqbeam_realtime "), std::string::npos);
  EXPECT_NE(metrics->body.find("\nqbeam_pm_qos_held "), std::string::npos);
}

TEST_F(Safety, APageElsewhereCannotChangeAnythingNorReachTheApiThroughAnotherName) {
  start();
  ASSERT_EQ(send("POST", "/api/v1/estop", nullptr)->status, 200);
  // A cross-site "simple" request (text/plain, no preflight) to reset the e-stop.
  std::string reply = raw_request(
      "POST /api/v1/fault/reset HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port_) +
      "\r\nOrigin: http://evil.example\r\nContent-Type: text/plain\r\nContent-Length: 0\r\n"
      "Connection: close\r\n\r\n");
  EXPECT_EQ(reply.substr(0, 12), "HTTP/1.1 403") << reply;
  EXPECT_NE(reply.find("cross_origin"), std::string::npos) << reply;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "safe");
  // DNS rebinding: the same daemon under a name an attacker controls, for a read, a change and
  // the stream.
  for (const char* line :
       {"GET /api/v1/status", "PUT /api/v1/mode", "GET /api/v1/telemetry/stream", "GET /"}) {
    reply =
        raw_request(std::string(line) + " HTTP/1.1\r\nHost: evil.example:" + std::to_string(port_) +
                    "\r\nContent-Type: application/json\r\nContent-Length: 16\r\n"
                    "Connection: close\r\n\r\n{\"mode\": \"idle\"}");
    EXPECT_EQ(reply.substr(0, 12), "HTTP/1.1 403") << line << ": " << reply;
    EXPECT_NE(reply.find("untrusted_host"), std::string::npos) << line;
  }
  // The daemon's own page, and curl (no Origin), still pass.
  auto own = send("POST", "/api/v1/fault/reset", nullptr,
                  {{"Origin", "http://127.0.0.1:" + std::to_string(port_)}});
  EXPECT_EQ(own->status, 200) << own->body;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");
}

TEST_F(Safety, AConfiguredOriginIsGrantedCorsAndAConfiguredHostIsAnswered) {
  start({"--set", "api.allowed_origins=https://ops.lab", "--set", "api.allowed_hosts=bench.lab"});
  auto res = client().Get("/api/v1/status", {{"Host", "bench.lab"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  res = client().Options("/api/v1/mode",
                         {{"Origin", "https://ops.lab"}, {"Access-Control-Request-Method", "PUT"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 204);
  EXPECT_EQ(res->get_header_value("Access-Control-Allow-Origin"), "https://ops.lab");
  res = client().Options(
      "/api/v1/mode", {{"Origin", "https://other.lab"}, {"Access-Control-Request-Method", "PUT"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 403);
  EXPECT_TRUE(res->get_header_value("Access-Control-Allow-Origin").empty());
  res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}}, {{"Origin", "https://ops.lab"}});
  EXPECT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(get_json("/api/v1/config").at("values").at("api.allowed_origins"),
            json::array({"https://ops.lab"}));
}

}  // namespace
}  // namespace qbeam
