// The REST API of the real qbeamd: httplib's client against the daemon on an ephemeral loopback
// port, on the simulated plant.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "support/api_fixture.hpp"
#include "support/daemon_process.hpp"
#include "support/temp_dir.hpp"
#include "support/timing_judge.hpp"

namespace qbeam {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

using Api = test::ApiTest;

TEST_F(Api, StatusReportsModeLoopStatisticsAndVersion) {
  start({"--sim-speed", "10"});
  const json s =
      wait_status([](const json& st) { return st.at("loop").at("periods").get<int>() > 0; }, 5s);
  EXPECT_EQ(s.at("mode"), "idle");
  EXPECT_EQ(s.at("version"), QBEAM_VERSION);
  EXPECT_EQ(s.at("plant").at("kind"), "simulated");
  EXPECT_FALSE(s.at("fault").at("latched").get<bool>());
  EXPECT_GT(s.at("loop").at("periods").get<int>(), 0);
  EXPECT_EQ(s.at("loop").at("overruns"), 0);
  EXPECT_GE(s.at("loop").at("wakeup_latency_us").at("max").get<double>(),
            s.at("loop").at("wakeup_latency_us").at("p50").get<double>() - 1.0);
  EXPECT_DOUBLE_EQ(s.at("loop").at("period_s").get<double>(), 0.3192);
  EXPECT_FALSE(s.at("learning").at("active").get<bool>());
}

/// Each thread of `pid`: its name and the CPUs it may run on (Cpus_allowed_list).
std::map<std::string, std::vector<std::string>> threads_cpus(pid_t pid) {
  std::map<std::string, std::vector<std::string>> out;
  const std::filesystem::path tasks = "/proc/" + std::to_string(pid) + "/task";
  for (const auto& task : std::filesystem::directory_iterator(tasks)) {
    std::string name = test::slurp(task.path() / "comm");
    name.erase(name.find_last_not_of('\n') + 1);
    std::istringstream status(test::slurp(task.path() / "status"));
    for (std::string line; std::getline(status, line);) {
      if (line.rfind("Cpus_allowed_list:", 0) == 0) {
        out[name].push_back(line.substr(line.find_first_not_of(" \t", 18)));
      }
    }
  }
  return out;
}

TEST_F(Api, WithTheLoopPinnedEveryOtherThreadIsKeptOffItsCpu) {
  const auto cpus = std::thread::hardware_concurrency();
  if (cpus < 2) {
    GTEST_SKIP() << "one CPU: nowhere else to keep the other threads";
  }
  const std::string loop_cpu = std::to_string(cpus - 1);
  start({"--sim-speed", "10", "--set", "serve.cpu=" + loop_cpu});
  wait_status([](const json& st) { return st.at("loop").at("periods").get<int>() > 0; }, 5s);
  get_json("/api/v1/status");  // the API's pool has served
  const auto threads = threads_cpus(daemon_.pid());
  ASSERT_EQ(threads.count("qbeam-loop"), 1U) << "the loop names itself";
  EXPECT_EQ(threads.at("qbeam-loop"), std::vector<std::string>{loop_cpu});
  const std::string others = cpus == 2 ? "0" : "0-" + std::to_string(cpus - 2);
  std::size_t checked = 0;
  for (const auto& [name, lists] : threads) {
    if (name == "qbeam-loop") {
      continue;
    }
    for (const auto& list : lists) {
      EXPECT_EQ(list, others) << name;
      ++checked;
    }
  }
  EXPECT_GE(checked, 2U) << "the main thread and the API's";
}

TEST_F(Api, ALearningSessionDrivenEntirelyThroughTheApi) {
  start({"--sim-speed", "400"});
  auto res =
      send("POST", "/api/v1/trials",
           json{{"trials", 3}, {"max_iterations", 150}, {"settle_iterations", 10}, {"seed", 5}});
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  const json session = json::parse(res->body);
  EXPECT_EQ(session.at("state"), "running");
  EXPECT_EQ(session.at("trials"), 3);
  const int id = session.at("id").get<int>();
  // A second session while one runs is a conflict.
  res = send("POST", "/api/v1/trials", json::object());
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "learning");

  const json running =
      wait_status([](const json& s) { return s.at("learning").at("active").get<bool>(); }, 5s);
  EXPECT_EQ(running.at("learning").at("max_iterations"), 150);
  const json done = wait_status(
      [](const json& s) {
        // The session completes, the network is installed, the gate tests it, then the mode
        // switches to what the gate chose: a status may fall between any two of them.
        const json& gate = s.at("learning").at("gate");
        return s.at("learning").at("session").at("state") == "completed" &&
               s.at("controllers").at("network").get<bool>() && !gate.is_null() &&
               s.at("mode") == gate.at("chosen");
      },
      60s);
  EXPECT_EQ(done.at("learning").at("ended").size(), 3U);
  // serve.after_learning if the network passed the gate, the fallback (LQR) if not.
  const json& gate = done.at("learning").at("gate");
  EXPECT_EQ(gate.at("wanted"), "network");
  EXPECT_EQ(gate.at("chosen"), gate.at("tests").at(1).at("passed").get<bool>() ? "network" : "lqr");

  const json list = get_json("/api/v1/trials");
  ASSERT_EQ(list.at("total"), 3);
  int iterations = 0;
  for (const auto& t : list.at("trials")) {
    EXPECT_EQ(t.at("session"), id);
    EXPECT_LE(t.at("iterations").get<int>(), 150);
    iterations += t.at("iterations").get<int>();
  }
  const json first = get_json("/api/v1/trials/" + list.at("trials")[0].at("id").get<std::string>());
  // The first observation, then one row per iteration.
  EXPECT_EQ(first.at("trajectory").at("position_cm").size(),
            static_cast<std::size_t>(first.at("iterations").get<int>() + 1));
  auto csv =
      client().Get("/api/v1/trials/" + first.at("id").get<std::string>(), {{"Accept", "text/csv"}});
  ASSERT_TRUE(csv);
  EXPECT_EQ(csv->get_header_value("Content-Type"), "text/csv");
  EXPECT_EQ(csv->body.rfind("iteration,t_s,position_cm,velocity_cm_s,angle_deg\n", 0), 0U);

  const json q = get_json("/api/v1/q");
  const long visits = test::total_visits(q);
  EXPECT_EQ(visits, iterations);  // one Q update per iteration
  EXPECT_EQ(q.at("state_edges_cm"), json({0.0, 8.0, 16.0, 24.0, 32.0, 40.0}));
  EXPECT_EQ(q.at("action_angles_deg").size(), 10U);

  const json policy = get_json("/api/v1/policy");
  EXPECT_EQ(policy.at("states").size(), 5U);
  ASSERT_TRUE(policy.at("network").is_object());
  EXPECT_EQ(policy.at("network").at("position_cm").size(), 81U);
  for (const auto& a : policy.at("network").at("angle_deg")) {
    EXPECT_LE(std::abs(a.get<double>()), 20.0 + 1e-9);
  }
}

TEST_F(Api, StopEndsTheSessionAndKeepsWhatWasLearned) {
  start({"--sim-speed", "100"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 50}})->status, 202);
  wait_status([](const json& s) { return s.at("loop").at("q_updates").get<int>() > 20; }, 20s);
  // Q is refused to change under a running session.
  EXPECT_EQ(send("DELETE", "/api/v1/q", nullptr)->status, 409);
  auto res = send("POST", "/api/v1/trials/stop", nullptr);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(json::parse(res->body).at("state"), "stopped");
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");
  EXPECT_EQ(send("POST", "/api/v1/trials/stop", nullptr)->status, 409);
  EXPECT_GT(test::total_visits(get_json("/api/v1/q")), 0);
  res = send("DELETE", "/api/v1/q", nullptr);
  ASSERT_EQ(res->status, 200) << res->body;
  const json cleared =
      get_json("/api/v1/q");  // held: a range-for over a temporary's member dangles
  for (const auto& row : cleared.at("values")) {
    for (const auto& v : row) {
      EXPECT_EQ(v.get<double>(), 0.0);
    }
  }
}

// A mode never ends a session by surprise: PUT /mode during learning is refused unless the request
// says to stop learning (the e-stop always goes through).
TEST_F(Api, AModeDuringLearningIsRefusedUnlessItSaysToStopLearning) {
  start({"--sim-speed", "100"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 50}})->status, 202);
  for (const char* mode : {"idle", "pid", "manual"}) {
    auto res = send("PUT", "/api/v1/mode", json{{"mode", mode}});
    EXPECT_EQ(res->status, 409) << mode;
    EXPECT_EQ(error_code(res), "learning") << mode;
    EXPECT_NE(res->body.find("stop_learning"), std::string::npos) << res->body;
  }
  json st = get_json("/api/v1/status");
  EXPECT_EQ(st.at("mode"), "learn");
  EXPECT_EQ(st.at("learning").at("session").at("state"), "running");
  EXPECT_EQ(send("PUT", "/api/v1/mode", json{{"mode", "pid"}, {"stop_learning", "yes"}})->status,
            400);
  auto res = send("PUT", "/api/v1/mode",
                  json{{"mode", "pid"}, {"setpoint_cm", 22.0}, {"stop_learning", true}});
  ASSERT_EQ(res->status, 200) << res->body;
  st = get_json("/api/v1/status");
  EXPECT_EQ(st.at("mode"), "pid");
  EXPECT_EQ(st.at("learning").at("session").at("state"), "stopped");
  // status.setpoint_cm is the active controller's: the baseline's now, the learned one in idle.
  EXPECT_DOUBLE_EQ(st.at("setpoint_cm").get<double>(), 22.0);
  EXPECT_DOUBLE_EQ(st.at("baseline_setpoint_cm").get<double>(), 22.0);
  ASSERT_EQ(send("PUT", "/api/v1/mode", json{{"mode", "idle"}})->status, 200);
  st = get_json("/api/v1/status");
  EXPECT_DOUBLE_EQ(st.at("setpoint_cm").get<double>(), st.at("learned_setpoint_cm").get<double>());
}

// DELETE /q takes the tabular policy with it: tabular mode is refused (and left) until something
// is learned again.
TEST_F(Api, AResetQLeavesNoTabularPolicyBehind) {
  start({"--sim-speed", "400"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 2}, {"max_iterations", 100}})->status,
            202);
  // Completed: the policy installed, the gate run and its mode chosen.
  wait_status(
      [](const json& s) {
        return s.at("controllers").at("tabular").get<bool>() &&
               s.at("learning").at("session").at("state") == "completed" &&
               s.at("mode") == s.at("learning").at("gate").at("chosen");
      },
      30s);
  // Two short trials learn too little to pass the gate; the test is of what DELETE /q does.
  const auto picked =
      send("PUT", "/api/v1/mode", json{{"mode", "tabular"}, {"accept_failed_gate", true}});
  ASSERT_EQ(picked->status, 200) << picked->body;
  ASSERT_EQ(send("DELETE", "/api/v1/q", nullptr)->status, 200);
  const json st = get_json("/api/v1/status");
  EXPECT_FALSE(st.at("controllers").at("tabular").get<bool>());
  EXPECT_TRUE(st.at("controllers").at("network").get<bool>());  // the network is its own
  EXPECT_EQ(st.at("mode"), "idle");
  auto res = send("PUT", "/api/v1/mode", json{{"mode", "tabular"}});
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "no_policy");
}

// A session's seed reproduces it: the auto-started session reports the seed it used (run.seed),
// and the same seed from an empty Q gives the same trials (starts, lengths, returns), the
// simulated sensor's noise included. A later unseeded session gets a seed of its own.
TEST_F(Api, ASessionsSeedReproducesIt) {
  start({"--sim-speed", "400", "--set", "serve.start_mode=learn", "--set", "learn.trials=4",
         "--set", "learn.max_iterations=200", "--set", "serve.resume=false"});
  const auto completed = [](const json& s) {
    const json& session = s.at("learning").at("session");
    return !session.is_null() && session.at("state") == "completed" &&
           !s.at("learning").at("gate").is_null() &&
           s.at("mode") == s.at("learning").at("gate").at("chosen");
  };
  const json first = wait_status(completed, 60s);
  EXPECT_EQ(first.at("learning").at("session").at("seed"), 1);  // run.seed
  const auto trials_of = [&](int session) {
    std::vector<std::string> out;
    const json list = get_json("/api/v1/trials?limit=1000");
    for (const auto& t : list.at("trials")) {
      if (t.at("session") == session) {
        out.push_back(t.at("start_cm").dump() + " " + t.at("iterations").dump() + " " +
                      t.at("ended").get<std::string>() + " " + t.at("return").dump());
      }
    }
    return out;
  };
  const auto auto_started = trials_of(1);
  ASSERT_EQ(auto_started.size(), 4U);

  ASSERT_EQ(send("DELETE", "/api/v1/q", nullptr)->status, 200);
  auto res = send("POST", "/api/v1/trials", json{{"seed", 1}});
  ASSERT_EQ(res->status, 202) << res->body;
  EXPECT_EQ(json::parse(res->body).at("seed"), 1);
  wait_status(
      [&](const json& s) { return completed(s) && s.at("learning").at("session").at("id") == 2; },
      60s);
  EXPECT_EQ(trials_of(2), auto_started);

  // Unseeded: a seed of its own, reported (not 0), different from the first.
  ASSERT_EQ(send("DELETE", "/api/v1/q", nullptr)->status, 200);
  res = send("POST", "/api/v1/trials", json::object());
  ASSERT_EQ(res->status, 202) << res->body;
  const auto seed = json::parse(res->body).at("seed").get<std::uint64_t>();
  EXPECT_NE(seed, 0U);
  EXPECT_NE(seed, 1U);
  EXPECT_LE(seed, (std::uint64_t{1} << 53) - 1);
  EXPECT_EQ(get_json("/api/v1/status").at("learning").at("session").at("seed"), seed);
}

TEST_F(Api, NetworkDownloadUploadDownloadIsByteIdentical) {
  start({"--sim-speed", "400"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 2}, {"max_iterations", 100}})->status,
            202);
  // The session's end done (an upload or a training while it is worked out is refused).
  wait_status(
      [](const json& s) {
        return s.at("controllers").at("network").get<bool>() &&
               s.at("learning").at("session").at("state") == "completed";
      },
      30s);
  auto first = client().Get("/api/v1/network");
  ASSERT_EQ(first->status, 200);
  auto put = client().Put("/api/v1/network", first->body, "application/json");
  ASSERT_EQ(put->status, 200) << put->body;
  auto second = client().Get("/api/v1/network");
  EXPECT_EQ(second->body, first->body);
  // The file the daemon persisted holds the same document.
  EXPECT_EQ(test::slurp(dir_ / "state" / "network.json"), first->body + "\n");
}

TEST_F(Api, TheFinePresetsNetworkReadsTheObserverAndTakesOnlyNetworksThatDo) {
  // net.inputs=observer (the fine preset's): the fitted network gets the beam's estimated angle
  // as a third input, says so in its input names, drives the loop, and round-trips; a network on
  // the readings is refused by name.
  start({"--sim-speed", "400", "--preset", "fine", "--set", "net.refine_generations=1"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 2}, {"max_iterations", 100}})->status,
            202);
  // The session's end done: an upload while it still installs what it learned is refused
  // (AModeAskedWhileASessionEndsHoldsAndUploadsWait).
  wait_status(
      [](const json& s) {
        return s.at("controllers").at("network").get<bool>() &&
               s.at("learning").at("session").at("state") == "completed";
      },
      60s);
  auto first = client().Get("/api/v1/network");
  ASSERT_EQ(first->status, 200);
  const json net = json::parse(first->body);
  EXPECT_EQ(net.at("inputs"),
            (json{"estimated_position_m", "estimated_velocity_m_s", "estimated_beam_angle_rad"}));
  EXPECT_EQ(net.at("input_ranges").size(), 3U);
  EXPECT_EQ(net.at("w1").at(0).size(), 3U);
  auto put = client().Put("/api/v1/network", first->body, "application/json");
  ASSERT_EQ(put->status, 200) << put->body;
  EXPECT_EQ(json::parse(put->body).at("inputs"), 3);
  EXPECT_EQ(client().Get("/api/v1/network")->body, first->body);
  ASSERT_EQ(
      send("PUT", "/api/v1/mode", json{{"mode", "network"}, {"accept_failed_gate", true}})->status,
      200);
  // The loop drives it, on the observer, period after period.
  const int periods = get_json("/api/v1/status").at("loop").at("periods").get<int>();
  const json status = wait_status(
      [&](const json& s) { return s.at("loop").at("periods").get<int>() > periods + 20; }, 10s);
  EXPECT_EQ(status.at("mode"), "network");
  EXPECT_FALSE(status.at("fault").at("latched").get<bool>());
  json readings = net;
  readings["inputs"] = {"position_m", "velocity_m_s"};
  readings["input_ranges"].erase(2);
  for (auto& row : readings["w1"]) {
    row.erase(2);
  }
  auto res = send("PUT", "/api/v1/network", readings);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "invalid_network");
  EXPECT_NE(json::parse(res->body).at("error").at("message").get<std::string>().find(
                "net.inputs=observer"),
            std::string::npos)
      << res->body;
}

TEST_F(Api, AModeAskedWhileASessionEndsHoldsAndUploadsWait) {
  // A session's end refines the network (here 300 generations: seconds) and then runs the gate.
  // A mode asked for meanwhile is what holds, and the verdict says it was overridden; an upload or
  // a training meanwhile is refused by name, since the session's end would replace it.
  start({"--sim-speed", "400", "--set", "net.refine_generations=300"});
  // The requests must land inside the session's end (release: about 5 s of refinement; they take
  // milliseconds): a stall of a second between the end and them is the machine's, not the
  // daemon's, and makes the test inconclusive rather than failed.
  test::TimingJudge timing(1.0);
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 2}, {"max_iterations", 100}})->status,
            202);
  wait_status([](const json& s) { return s.at("learning").at("sessions_completed") == 1; }, 30s);
  const auto train = send("POST", "/api/v1/network/train", nullptr);
  const auto asked = send("PUT", "/api/v1/mode", json{{"mode", "pid"}});
  ASSERT_EQ(asked->status, 200) << asked->body;
  const json during = get_json("/api/v1/status");
  const bool still_finishing = during.at("learning").at("session").at("state") == "running";
  const json done = wait_status(
      [](const json& s) { return s.at("learning").at("session").at("state") == "completed"; },
      120s);
  EXPECT_EQ(done.at("mode"), "pid");
  const json& gate = done.at("learning").at("gate");
  EXPECT_EQ(gate.at("session"), 1);
  timing.expect(still_finishing,
                "the requests inside the session's end (it was over before them: " +
                    during.at("learning").dump() + ")");
  if (still_finishing) {
    EXPECT_EQ(train->status, 409) << train->body;
    EXPECT_EQ(error_code(train), "finishing");
    EXPECT_EQ(gate.at("overridden_by"), "pid") << gate;
    EXPECT_NE(daemon_.log().find("not switched to, since mode pid was asked for"),
              std::string::npos)
        << daemon_.log();
  }
  // Once it is done, a mode is taken as before.
  EXPECT_EQ(send("PUT", "/api/v1/mode", json{{"mode", "lqr"}})->status, 200);
  QBEAM_TIMING_VERDICT(timing);
}

TEST_F(Api, LearningUntilTheGatePassesGoesOnInRoundsUntilALearnedControllerDrives) {
  // The README's quick start, session seed 1: after the paper's 20 trials both learned
  // controllers fail the gate (tabular from 3 of 6 starts, the network from 1). With
  // learn.until=gate the daemon learns on, Q carried over, and the network drives after round 3.
  start({"--sim-speed", "400", "--set", "learn.until=gate"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"seed", 1}})->status, 202);
  const json done = wait_status(
      [](const json& s) {
        const json& session = s.at("learning").at("session");
        return !session.is_null() && session.at("state") == "completed" &&
               !session.at("outcome").get<std::string>().starts_with("round ");
      },
      110s);
  const json& session = done.at("learning").at("session");
  EXPECT_EQ(session.at("id"), 3) << session;
  EXPECT_EQ(session.at("round"), 3);
  EXPECT_EQ(session.at("rounds_trials"), 40);
  EXPECT_EQ(session.at("restarts"), 0);
  EXPECT_EQ(session.at("outcome"),
            "network drives after 3 rounds (60 trials): it passed the gate from every start");
  EXPECT_EQ(done.at("mode"), "network");
  EXPECT_EQ(done.at("learning").at("gate").at("chosen"), "network");
  const json sessions = get_json("/api/v1/trials").at("sessions");
  ASSERT_EQ(sessions.size(), 3U);
  for (int i = 0; i < 2; ++i) {
    const auto outcome = sessions[static_cast<std::size_t>(i)].at("outcome").get<std::string>();
    EXPECT_NE(outcome.find("neither learned controller passed the gate"), std::string::npos)
        << outcome;
    EXPECT_NE(outcome.find("learning goes on in round " + std::to_string(i + 2)), std::string::npos)
        << outcome;
  }
  // The gate's log line of a round that fails says that learning goes on, not that the fallback
  // holds the ball.
  const std::string log = daemon_.log();
  EXPECT_NE(log.find("; learning goes on in round 2\n"), std::string::npos) << log;
  EXPECT_NE(log.find("; learning goes on in round 3\n"), std::string::npos) << log;
  EXPECT_EQ(log.find("holds the ball"), std::string::npos) << log;
  // Round 1 is the paper's session (trials up to 1000 iterations); the rounds after it refine
  // that Q with trials of learn.later_max_iterations (200) at most.
  EXPECT_EQ(sessions[0].at("max_iterations"), 1000);
  EXPECT_EQ(sessions[1].at("max_iterations"), 200);
  EXPECT_EQ(sessions[2].at("max_iterations"), 200);
  const json trials = get_json("/api/v1/trials?offset=20&limit=100").at("trials");
  ASSERT_EQ(trials.size(), 40U);
  for (const auto& trial : trials) {
    EXPECT_LE(trial.at("iterations").get<int>(), 200) << trial;
  }
}

TEST_F(Api, ADaemonKilledInTheMiddleOfARoundKeepsWhatItLearnedAndReportsTheRoundStopped) {
  // Seed 1 fails the gate after round 1, so round 2 learns on; SIGKILL while it runs. The
  // restarted daemon has every update of every trial on record (Q is saved at each trial's end,
  // before the trial's record), and says round 2 was stopped, not that it completed.
  start({"--sim-speed", "400", "--set", "learn.until=gate"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"seed", 1}})->status, 202);
  wait_status(
      [](const json& s) {
        const json& session = s.at("learning").at("session");
        return !session.is_null() && session.at("id") == 2 &&
               session.at("ended_trials").get<int>() >= 3;
      },
      120s);  // a hang guard: 4 s in release
  daemon_.kill_hard();
  std::filesystem::remove(dir_ / "stderr");  // the next daemon's port line, not this one's
  start();
  const json listing = get_json("/api/v1/trials?offset=0&limit=1000");
  const json& sessions = listing.at("sessions");
  ASSERT_EQ(sessions.size(), 2U) << sessions;
  EXPECT_EQ(sessions[0].at("state"), "completed");
  EXPECT_NE(sessions[0].at("outcome").get<std::string>().find("learning goes on in round 2"),
            std::string::npos)
      << sessions[0];
  EXPECT_EQ(sessions[1].at("state"), "stopped") << sessions[1];
  EXPECT_EQ(sessions[1].at("round"), 2);
  EXPECT_EQ(sessions[1].at("rounds_trials"), 20);
  const int ended = sessions[1].at("ended_trials").get<int>();
  // The status counted 3; the newest of them may have been killed before its record reached the
  // disk (its updates are in Q, below).
  EXPECT_GE(ended, 2);
  ASSERT_EQ(listing.at("total"), 20 + ended);
  long iterations = 0;
  int max_iterations = 0;
  for (const auto& trial : listing.at("trials")) {
    iterations += trial.at("iterations").get<long>();
    max_iterations = std::max(max_iterations, trial.at("iterations").get<int>());
  }
  const long visits = test::total_visits(get_json("/api/v1/q"));
  // One update per iteration; at most one trial's more when the kill fell between its Q and its
  // record.
  EXPECT_GE(visits, iterations);
  EXPECT_LE(visits, iterations + 200);
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");  // serve.start_mode=idle: no round 3
}

TEST_F(Api, LearningUntilTheGatePassesStartsAFreshQAndAtTheCapHandsOverToTheFallback) {
  // Two short trials a round learn too little to pass: round 2 starts from a fresh Q
  // (learn.restart_rounds=1), and after learn.max_rounds=2 the fallback holds the ball, with the
  // reason and what to try.
  start({"--sim-speed", "400", "--set", "learn.until=gate", "--set", "learn.max_rounds=2", "--set",
         "learn.restart_rounds=1"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 2}, {"max_iterations", 100}})->status,
            202);
  const json done = wait_status(
      [](const json& s) {
        const json& session = s.at("learning").at("session");
        return !session.is_null() && session.at("id") == 2 && session.at("state") == "completed";
      },
      60s);
  const json& session = done.at("learning").at("session");
  EXPECT_EQ(session.at("round"), 2);
  EXPECT_EQ(session.at("restarts"), 1);
  const std::string outcome = session.at("outcome").get<std::string>();
  EXPECT_NE(outcome.find("the cap was reached and lqr holds the ball"), std::string::npos)
      << outcome;
  EXPECT_NE(outcome.find("the fine preset"), std::string::npos) << outcome;
  EXPECT_EQ(done.at("mode"), "lqr");
  const json first = get_json("/api/v1/trials").at("sessions").at(0);
  EXPECT_NE(first.at("outcome").get<std::string>().find("round 2 from a fresh Q"),
            std::string::npos)
      << first;
  // The fresh Q learned round 2 alone: its visits are those of two trials.
  const long visits = test::total_visits(get_json("/api/v1/q"));
  EXPECT_LE(visits, 2 * 100) << "Q kept round 1's visits";
}

TEST_F(Api, WithRefinementSetTheNetworkIsRefinedAtSessionEndAndByTrain) {
  // net.refine_generations: the session's end and POST /network/train refine the fitted network
  // in simulated trials on the daemon's plant model (3 generations of 16 pairs × 2 × 4 trials,
  // and 2 × 32 validation trials).
  start({"--sim-speed", "400", "--set", "net.refine_generations=3"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 2}, {"max_iterations", 100}})->status,
            202);
  // The session's end done (an upload or a training while it is worked out is refused).
  wait_status(
      [](const json& s) {
        return s.at("controllers").at("network").get<bool>() &&
               s.at("learning").at("session").at("state") == "completed";
      },
      30s);
  auto res = send("POST", "/api/v1/network/train", nullptr);
  ASSERT_EQ(res->status, 200) << res->body;
  const json body = json::parse(res->body);
  const json& refine = body.at("refine");
  EXPECT_EQ(refine.at("generations"), 3);
  EXPECT_EQ(refine.at("trials"), 3 * 16 * 2 * 4 + 2 * 32);
  const double before = refine.at("validation_return_before").get<double>();
  const double after = refine.at("validation_return_after").get<double>();
  EXPECT_LT(before, 0.0);
  EXPECT_EQ(refine.at("kept").get<bool>(), after > before) << before << " -> " << after;
  const std::string log = test::slurp(dir_ / "stderr");
  EXPECT_NE(log.find("refining the network in 384 simulated trials"), std::string::npos) << log;
  EXPECT_NE(log.find("refined in 448 simulated trials, validation return"), std::string::npos)
      << log;
}

TEST_F(Api, AnUploadedNetworkIsValidatedAndNamesTheBrokenField) {
  start();
  EXPECT_EQ(client().Get("/api/v1/network")->status, 404);
  auto res = send("POST", "/api/v1/network/train", nullptr);
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "nothing_learned");
  res = send("PUT", "/api/v1/network", json{{"format", "qbeam-mlp-1"}});
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "invalid_network");
  // A valid network of one input and 3 hidden units, then a NaN weight in it.
  json net{{"format", "qbeam-mlp-1"},
           {"inputs", {"position_m"}},
           {"output", "angle_rad"},
           {"hidden_units", 3},
           {"activation", "tanh"},
           {"input_ranges", {{0.0, 0.4}}},
           {"output_range", {-0.349, 0.349}},
           {"w1", {{0.5}, {-0.5}, {1.0}}},
           {"b1", {0.0, 0.1, -0.1}},
           {"w2", {0.3, -0.2, 0.1}},
           {"b2", 0.0}};
  res = send("PUT", "/api/v1/network", net);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_TRUE(get_json("/api/v1/status").at("controllers").at("network").get<bool>());
  // Three arbitrary hidden units do not balance anything: the gate says so, and the mode that
  // would drive with them is refused unless the request accepts that.
  const json gate = json::parse(res->body).at("gate");
  EXPECT_EQ(gate.at("source"), "PUT /network");
  EXPECT_FALSE(gate.at("passed").get<bool>());
  EXPECT_EQ(error_code(send("PUT", "/api/v1/mode", json{{"mode", "network"}})), "gate_failed");
  EXPECT_EQ(
      send("PUT", "/api/v1/mode", json{{"mode", "network"}, {"accept_failed_gate", true}})->status,
      200);
  net["w2"][1] = "x";
  res = send("PUT", "/api/v1/network", net);
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(json::parse(res->body).at("error").at("message").get<std::string>().find("w2"),
            std::string::npos)
      << res->body;
}

TEST_F(Api, QUploadMustMatchTheGridAndInstallsItsPolicy) {
  start();
  json q = get_json("/api/v1/q");
  EXPECT_FALSE(get_json("/api/v1/status").at("controllers").at("tabular").get<bool>());
  for (std::size_t s = 0; s < 5; ++s) {
    q["values"][s][s] = 1.0;
    q["visits"][s][s] = 1;
  }
  auto res = send("PUT", "/api/v1/q", q);
  ASSERT_EQ(res->status, 200) << res->body;
  const json back = get_json("/api/v1/q");
  EXPECT_EQ(back.at("values"), q.at("values"));
  EXPECT_EQ(back.at("visits"), q.at("visits"));
  const json policy = get_json("/api/v1/policy");
  for (std::size_t s = 0; s < 5; ++s) {
    EXPECT_EQ(policy.at("states")[s].at("action"), static_cast<int>(s));
  }
  wait_status([](const json& s) { return s.at("controllers").at("tabular").get<bool>(); }, 5s);
  EXPECT_FALSE(json::parse(res->body).at("gate").at("passed").get<bool>()) << res->body;
  EXPECT_EQ(
      send("PUT", "/api/v1/mode", json{{"mode", "tabular"}, {"accept_failed_gate", true}})->status,
      200);
  q["values"].erase(4);
  q["states"] = 4;
  res = send("PUT", "/api/v1/q", q);
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("does not match the grid"), std::string::npos) << res->body;
}

TEST_F(Api, ModesSetpointsAndTheLatchedEmergencyStop) {
  start({"--sim-speed", "10"});
  auto res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}, {"setpoint_cm", 25.0}});
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_DOUBLE_EQ(get_json("/api/v1/status").at("setpoint_cm").get<double>(), 25.0);
  res = send("PUT", "/api/v1/mode", json{{"mode", "manual"}, {"angle_deg", 5.0}});
  ASSERT_EQ(res->status, 200) << res->body;
  const json s = get_json("/api/v1/status");
  EXPECT_EQ(s.at("mode"), "manual");
  EXPECT_DOUBLE_EQ(s.at("manual_angle_deg").get<double>(), 5.0);
  // Each broken rule is named.
  res = send("PUT", "/api/v1/mode", json{{"mode", "warp"}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("warp"), std::string::npos);
  res = send("PUT", "/api/v1/mode", json{{"mode", "manual"}, {"angle_deg", 45.0}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("angle_deg"), std::string::npos);
  res = send("PUT", "/api/v1/mode", json{{"mode", "tabular"}, {"setpoint_cm", 10}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("setpoint_cm"), std::string::npos);
  res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}, {"gain", 1}});
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "unknown_field");
  res = send("PUT", "/api/v1/mode", json{{"mode", "tabular"}});
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "no_policy");

  EXPECT_EQ(send("POST", "/api/v1/fault/reset", nullptr)->status, 409);
  ASSERT_EQ(send("POST", "/api/v1/estop", nullptr)->status, 200);
  const json safe = get_json("/api/v1/status");
  EXPECT_EQ(safe.at("mode"), "safe");
  EXPECT_EQ(safe.at("fault").at("reason"), "estop");
  // The beam is levelled from the next period on.
  wait_status([](const json& st) { return st.at("angle_deg").get<double>() == 0.0; }, 2s);
  res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}});
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "fault_latched");
  EXPECT_EQ(send("POST", "/api/v1/trials", json::object())->status, 409);
  ASSERT_EQ(send("POST", "/api/v1/fault/reset", nullptr)->status, 200);
  // Safe asked for as a mode latches the same way, and says that it was asked for as a mode, not
  // pressed as the emergency stop.
  ASSERT_EQ(send("PUT", "/api/v1/mode", json{{"mode", "safe"}})->status, 200);
  EXPECT_EQ(get_json("/api/v1/status").at("fault").at("reason"), "mode_safe");
  ASSERT_EQ(send("POST", "/api/v1/fault/reset", nullptr)->status, 200);
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");
}

TEST_F(Api, ConfigPatchTakesRuntimeKeysOnlyThroughTheDeclarations) {
  start();
  json c = get_json("/api/v1/config");
  EXPECT_EQ(c.at("values").at("learn.trials"), 20);
  EXPECT_EQ(c.at("values").at("serve.after_learning"), "network");
  EXPECT_EQ(c.at("preset"), "paper");
  auto res =
      send("PATCH", "/api/v1/config", json{{"learn.trials", 4}, {"serve.after_learning", "pid"}});
  ASSERT_EQ(res->status, 200) << res->body;
  c = json::parse(res->body);
  EXPECT_EQ(c.at("values").at("learn.trials"), 4);
  EXPECT_EQ(c.at("values").at("serve.after_learning"), "pid");
  res = send("PATCH", "/api/v1/config", json{{"learn.gamma", 0.5}});
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "not_runtime");
  res = send("PATCH", "/api/v1/config", json{{"learn.nonsense", 1}});
  EXPECT_EQ(error_code(res), "unknown_key");
  res = send("PATCH", "/api/v1/config", json{{"learn.trials", 0}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("learn.trials"), std::string::npos) << res->body;
  // Nothing of a refused patch was applied.
  res = send("PATCH", "/api/v1/config", json{{"learn.max_iterations", 50}, {"learn.trials", -1}});
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(get_json("/api/v1/config").at("values").at("learn.max_iterations"), 1000);
  // The patched default is what the next session runs.
  res = send("POST", "/api/v1/trials", json::object());
  ASSERT_EQ(res->status, 202);
  EXPECT_EQ(json::parse(res->body).at("trials"), 4);
}

TEST_F(Api, ErrorClassesHaveJsonBodies) {
  start();
  auto res = client().Get("/api/v1/nothing");
  EXPECT_EQ(res->status, 404);
  EXPECT_EQ(error_code(res), "not_found");
  res = client().Delete("/api/v1/status");
  EXPECT_EQ(res->status, 405);
  EXPECT_EQ(res->get_header_value("Allow"), "GET");
  EXPECT_EQ(error_code(res), "method_not_allowed");
  res = client().Get("/api/v1/trials/s9999-t0001");
  EXPECT_EQ(res->status, 404);
  res = client().Get("/api/v1/trials/..%2f..%2fq.json");
  EXPECT_EQ(res->status, 404);
  res = client().Get("/api/v1/trials?limit=0");
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("limit"), std::string::npos);
  res = client().Get("/api/v1/telemetry?since=abc");
  EXPECT_EQ(res->status, 400);
  // Bodies: not JSON, wrong type, too deep, too large, chunked.
  res = client().Put("/api/v1/mode", "{\"mode\":", "application/json");
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "invalid_json");
  res = client().Put("/api/v1/mode", "mode=pid", "application/x-www-form-urlencoded");
  EXPECT_EQ(res->status, 415);
  res =
      client().Put("/api/v1/mode", std::string(40, '[') + std::string(40, ']'), "application/json");
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "too_deep");
  // Over the limit: refused on its Content-Length, before the body is read.
  std::string reply = raw_request(
      "PUT /api/v1/network HTTP/1.1\r\nHost: 127.0.0.1\r\n"
      "Content-Type: application/json\r\nContent-Length: 2000000\r\n\r\n{");
  EXPECT_EQ(reply.rfind("HTTP/1.1 413", 0), 0U) << reply;
  EXPECT_NE(reply.find("\"body_too_large\""), std::string::npos) << reply;
  // A chunked body, sent in one piece with its headers: the server answers 411 on the headers
  // and closes; a body still in flight then could turn the close into a reset (as for the 413
  // above), so the test does not leave one in flight.
  reply = raw_request(
      "PUT /api/v1/mode HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
      "Transfer-Encoding: chunked\r\n\r\ne\r\n{\"mode\":\"pid\"}\r\n0\r\n\r\n");
  EXPECT_EQ(reply.rfind("HTTP/1.1 411", 0), 0U) << reply;
  EXPECT_NE(reply.find("\"length_required\""), std::string::npos) << reply;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");  // nothing of it was applied
  // The daemon still answers.
  EXPECT_EQ(client().Get("/api/v1/status")->status, 200);
}

TEST_F(Api, ATokenGuardsEveryWriteButTheEmergencyStop) {
  start({}, {"QBEAM_API_TOKEN=s3cret-token"});
  EXPECT_NE(daemon_.log().find("mutating requests need the token"), std::string::npos);
  EXPECT_EQ(client().Get("/api/v1/status")->status, 200);  // reads are open
  EXPECT_EQ(get_json("/api/v1/status").at("writes_need_token"), true);
  auto res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}});
  EXPECT_EQ(res->status, 401);
  EXPECT_EQ(res->get_header_value("WWW-Authenticate"), "Bearer");
  EXPECT_EQ(error_code(res), "unauthorized");
  res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}}, {{"Authorization", "Bearer wrong"}});
  EXPECT_EQ(res->status, 403);
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");
  // A stop only makes the rig safer: taken with no token, and with a wrong one.
  res = send("POST", "/api/v1/estop", nullptr);
  EXPECT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "safe");
  EXPECT_EQ(send("POST", "/api/v1/estop", nullptr, {{"Authorization", "Bearer wrong"}})->status,
            200);
  // Its reset is a write like any other.
  res = send("POST", "/api/v1/fault/reset", nullptr);
  EXPECT_EQ(res->status, 401);
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "safe");
  res = send("POST", "/api/v1/fault/reset", nullptr, {{"Authorization", "Bearer s3cret-token"}});
  EXPECT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");
}

TEST_F(Api, WithoutATokenTheStatusSaysWritesNeedNone) {
  start();
  EXPECT_EQ(get_json("/api/v1/status").at("writes_need_token"), false);
}

TEST_F(Api, ANonLoopbackAddressWithoutATokenIsRefusedAtStart) {
  daemon_.start({"serve", "--http", "0.0.0.0:0", "--state-dir", (dir_ / "state").string()},
                dir_ / "stderr");
  // A configuration error: exit 2 (CONFIG.md), which systemd does not restart.
  EXPECT_EQ(daemon_.wait_exit(10s), 2);
  EXPECT_NE(daemon_.log().find("needs a token"), std::string::npos) << daemon_.log();
}

TEST_F(Api, ASecondDaemonOnTheSamePortIsRefusedAtStart) {
  start();
  test::DaemonProcess second;
  second.start({"serve", "--http", "127.0.0.1:" + std::to_string(port_), "--state-dir",
                (dir_ / "state2").string()},
               dir_ / "second.log");
  EXPECT_EQ(second.wait_exit(10s), 1);
  EXPECT_NE(second.log().find("cannot listen on 127.0.0.1:" + std::to_string(port_)),
            std::string::npos)
      << second.log();
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");  // the first one serves on
}

TEST_F(Api, TelemetryPagesBySequenceNumber) {
  start({"--set", "learn.period_s=0.01"});
  std::this_thread::sleep_for(500ms);
  const json page = get_json("/api/v1/telemetry?limit=20");
  ASSERT_EQ(page.at("samples").size(), 20U);
  const auto first = page.at("samples")[0].at("seq").get<std::uint64_t>();
  for (std::size_t i = 1; i < 20; ++i) {
    EXPECT_EQ(page.at("samples")[i].at("seq").get<std::uint64_t>(), first + i);
  }
  std::this_thread::sleep_for(200ms);
  const json next = get_json("/api/v1/telemetry?since=" + std::to_string(first + 19) + "&limit=5");
  ASSERT_EQ(next.at("samples").size(), 5U);
  EXPECT_EQ(next.at("samples")[0].at("seq").get<std::uint64_t>(), first + 20);
  const json sample = next.at("samples")[0];
  for (const char* key : {"t_s", "position_cm", "velocity_cm_s", "angle_deg", "setpoint_cm"}) {
    EXPECT_TRUE(sample.at(key).is_number()) << key;
  }
  EXPECT_EQ(sample.at("mode"), "idle");
}

/// Reads an event stream, collecting the ids of data events, until `stop` says so.
struct SseReader {
  std::vector<std::uint64_t> ids;
  int gaps = 0;
  std::vector<std::string> restarts;  ///< `event: restart` events, whole
  std::string run;                    ///< the run of the newest id (`<sequence>@<run>`)
  std::string buffer;

  bool feed(const char* data, std::size_t length) {
    buffer.append(data, length);
    std::size_t end = 0;
    while ((end = buffer.find("\n\n")) != std::string::npos) {
      const std::string event = buffer.substr(0, end);
      buffer.erase(0, end + 2);
      if (event.find("event: gap") != std::string::npos) {
        ++gaps;
      }
      if (event.find("event: restart") != std::string::npos) {
        restarts.push_back(event);
      }
      const auto id_at = event.find("id: ");
      const auto at = id_at == std::string::npos ? id_at : event.find('@', id_at);
      if (at != std::string::npos) {
        run = event.substr(at + 1, event.find('\n', at) - at - 1);
      }
      const auto id = event.find("id: ");
      if (id != std::string::npos) {
        ids.push_back(std::stoull(event.substr(id + 4)));
      }
    }
    return true;
  }
};

TEST_F(Api, SseStreamHasNoGapsForTenSecondsAt100HzAndResumes) {
  start({"--set", "learn.period_s=0.01"});
  SseReader reader;
  const auto until = std::chrono::steady_clock::now() + 10s;
  auto c = client();
  auto res = c.Get("/api/v1/telemetry/stream", [&](const char* data, std::size_t length) {
    reader.feed(data, length);
    return std::chrono::steady_clock::now() < until;
  });
  ASSERT_GE(reader.ids.size(), 900U) << "10 s at 100 Hz";
  for (std::size_t i = 1; i < reader.ids.size(); ++i) {
    ASSERT_EQ(reader.ids[i], reader.ids[i - 1] + 1) << "gap at " << i;
  }
  EXPECT_EQ(reader.gaps, 0);
  // Reconnect a second later with Last-Event-ID: the stream carries on from the next sample.
  std::this_thread::sleep_for(1s);
  SseReader resumed;
  const std::uint64_t last = reader.ids.back();
  res = c.Get("/api/v1/telemetry/stream", {{"Last-Event-ID", std::to_string(last)}},
              [&](const char* data, std::size_t length) {
                resumed.feed(data, length);
                return resumed.ids.size() < 200;
              });
  ASSERT_GE(resumed.ids.size(), 200U);
  EXPECT_EQ(resumed.ids.front(), last + 1);
  for (std::size_t i = 1; i < resumed.ids.size(); ++i) {
    ASSERT_EQ(resumed.ids[i], resumed.ids[i - 1] + 1);
  }
  EXPECT_EQ(resumed.gaps, 0);
}

// An id from an earlier run of the daemon (it restarted while a page was open) starts the stream
// afresh with `event: restart`, rather than waiting for a sequence number this run has not
// reached; a malformed one is named.
TEST_F(Api, AStreamResumedFromAnEarlierRunSaysSoAndStartsAfresh) {
  start({"--set", "learn.period_s=0.01"});
  auto c = client();
  SseReader first;
  c.Get("/api/v1/telemetry/stream", [&](const char* data, std::size_t length) {
    first.feed(data, length);
    return first.ids.size() < 5;
  });
  ASSERT_EQ(first.run.size(), 16U) << first.run;
  const std::uint64_t newest = first.ids.back();
  SseReader resumed;
  const std::string earlier = std::to_string(newest + 100000) + "@0123456789abcdef";
  c.Get("/api/v1/telemetry/stream", {{"Last-Event-ID", earlier}},
        [&](const char* data, std::size_t length) {
          resumed.feed(data, length);
          return resumed.ids.size() < 5;
        });
  ASSERT_EQ(resumed.restarts.size(), 1U);
  EXPECT_NE(resumed.restarts[0].find("\"previous_run\":\"0123456789abcdef\""), std::string::npos)
      << resumed.restarts[0];
  EXPECT_NE(resumed.restarts[0].find("\"run\":\"" + first.run + "\""), std::string::npos);
  ASSERT_FALSE(resumed.ids.empty());
  EXPECT_GT(resumed.ids.front(), newest);           // this run's samples, at once
  EXPECT_LT(resumed.ids.front(), newest + 100000);  // not after the earlier run's number
  EXPECT_EQ(resumed.run, first.run);
  // The same run's id resumes exactly after it.
  SseReader same;
  c.Get("/api/v1/telemetry/stream",
        {{"Last-Event-ID", std::to_string(resumed.ids.back()) + "@" + first.run}},
        [&](const char* data, std::size_t length) {
          same.feed(data, length);
          return same.ids.empty();
        });
  EXPECT_TRUE(same.restarts.empty());
  ASSERT_FALSE(same.ids.empty());
  EXPECT_EQ(same.ids.front(), resumed.ids.back() + 1);
  for (const char* bad : {"12@not-hex", "@0123", "12@0123456789abcdef0"}) {
    auto res = c.Get("/api/v1/telemetry/stream", {{"Last-Event-ID", bad}});
    ASSERT_TRUE(res) << bad;
    EXPECT_EQ(res->status, 400) << bad;
    EXPECT_EQ(error_code(res), "invalid_header") << bad;
  }
}

TEST_F(Api, StreamsAreBoundedAndNeverStarveRequests) {
  start({"--set", "learn.period_s=0.01"});
  std::atomic<bool> stop{false};
  std::atomic<int> open{0};
  std::vector<std::thread> streams;
  streams.reserve(4);
  for (int i = 0; i < 4; ++i) {
    streams.emplace_back([&] {
      auto c = client();
      bool counted = false;
      c.Get("/api/v1/telemetry/stream", [&](const char*, std::size_t) {
        if (!counted) {
          counted = true;
          ++open;
        }
        return !stop.load();
      });
    });
  }
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (open.load() < 4 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_EQ(open.load(), 4) << daemon_.log();
  auto res = client().Get("/api/v1/telemetry/stream");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 503);
  EXPECT_EQ(error_code(res), "too_many_streams");
  // Ordinary requests are answered while every stream is open.
  for (int i = 0; i < 20; ++i) {
    ASSERT_EQ(client().Get("/api/v1/status")->status, 200);
  }
  stop = true;
  for (auto& t : streams) {
    t.join();
  }
  // Closed streams free their slots.
  const auto retry_until = std::chrono::steady_clock::now() + 5s;
  bool reopened = false;
  while (!reopened && std::chrono::steady_clock::now() < retry_until) {
    int events = 0;
    auto again = client().Get("/api/v1/telemetry/stream",
                              [&](const char*, std::size_t) { return ++events < 3; });
    reopened = events >= 3;
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_TRUE(reopened);
}

/// The Prometheus text format 0.0.4, strictly: every sample belongs to a family declared by HELP
/// and TYPE, names and labels are well formed, values parse, histograms are cumulative with +Inf
/// equal to _count.
void check_exposition(const std::string& text, std::set<std::string>& families) {
  const std::regex help(R"(# HELP ([a-zA-Z_:][a-zA-Z0-9_:]*) .+)");
  const std::regex type(R"(# TYPE ([a-zA-Z_:][a-zA-Z0-9_:]*) (counter|gauge|histogram|untyped))");
  const std::regex sample(
      R"(([a-zA-Z_:][a-zA-Z0-9_:]*)(\{([a-zA-Z_][a-zA-Z0-9_]*="[^"\\]*")(,[a-zA-Z_][a-zA-Z0-9_]*="[^"\\]*")*\})? ([-+]?[0-9.eE+-]+|\+Inf|-Inf|NaN))");
  std::map<std::string, std::string> types;
  std::istringstream in(text);
  std::string line;
  std::string current;
  double last_bucket = -1;
  while (std::getline(in, line)) {
    std::smatch m;
    if (std::regex_match(line, m, help)) {
      current = m[1];
      ASSERT_TRUE(families.insert(current).second) << "family twice: " << current;
      last_bucket = -1;
    } else if (std::regex_match(line, m, type)) {
      ASSERT_EQ(m[1], current) << line;
      types[current] = m[2];
    } else {
      ASSERT_TRUE(std::regex_match(line, m, sample)) << "not a sample: " << line;
      const std::string name = m[1];
      ASSERT_EQ(name.rfind(current, 0), 0U) << name << " outside its family " << current;
      const double value = std::stod(m[5] == "+Inf" ? std::string("inf") : std::string(m[5]));
      if (types[current] == "counter") {
        EXPECT_GE(value, 0.0) << line;
        EXPECT_EQ(current.substr(current.size() - 6), "_total") << current;
      }
      if (name == current + "_bucket") {
        EXPECT_GE(value, last_bucket) << "buckets must be cumulative: " << line;
        last_bucket = value;
      }
      if (name == current + "_count") {
        EXPECT_EQ(value, last_bucket) << "+Inf bucket and _count differ in " << current;
      }
    }
  }
}

TEST_F(Api, MetricsParseAsTheExpositionFormat) {
  start({"--sim-speed", "10"});
  client().Get("/api/v1/nothing");  // one 404 to count
  // The server counts a request once its response is written, which can trail the client's
  // read of it: ask again until the count is there (or 2 s pass).
  auto res = client().Get("/metrics");
  for (int i = 0; i < 100 && res && res->body.find("{code=\"404\"} 1") == std::string::npos; ++i) {
    std::this_thread::sleep_for(20ms);
    res = client().Get("/metrics");
  }
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/plain; version=0.0.4; charset=utf-8");
  std::set<std::string> families;
  check_exposition(res->body, families);
  for (const char* f : {"qbeam_loop_wakeup_latency_seconds", "qbeam_loop_compute_seconds",
                        "qbeam_loop_overruns_total", "qbeam_telemetry_drops_total",
                        "qbeam_serial_errors_total", "qbeam_trials_total", "qbeam_q_updates_total",
                        "qbeam_http_requests_total", "qbeam_build_info"}) {
    EXPECT_TRUE(families.contains(f)) << f;
  }
  EXPECT_NE(res->body.find("qbeam_http_requests_total{code=\"404\"} 1"), std::string::npos);
  EXPECT_NE(res->body.find("qbeam_build_info{version=\"" QBEAM_VERSION "\"} 1"), std::string::npos);
}

int open_connection(int port) { return test::connect_loopback(port); }

TEST_F(Api, SlowLorisClientsAndIdleConnectionsDoNotStarveTheApi) {
  start({"--set", "learn.period_s=0.01", "--set", "serve.start_mode=pid"});
  test::TimingJudge timing(0.009);
  const int overruns_before = wait_status([](const json& s) { return s.at("mode") == "pid"; }, 5s)
                                  .at("loop")
                                  .at("overruns")
                                  .get<int>();
  // 24 clients trickle a request one byte every 200 ms (each holds a server thread as long as it
  // keeps trickling); 24 more connect and say nothing.
  std::vector<int> slow;
  std::vector<int> idle;
  for (int i = 0; i < 24; ++i) {
    slow.push_back(open_connection(port_));
    idle.push_back(open_connection(port_));
    ASSERT_GE(slow.back(), 0);
    ASSERT_GE(idle.back(), 0);
  }
  std::atomic<bool> stop{false};
  struct Joiner {  // stops the trickle however the test ends
    std::atomic<bool>& stop;
    std::thread thread;
    ~Joiner() {
      stop = true;
      if (thread.joinable()) {
        thread.join();
      }
    }
  } trickle{stop, std::thread([&] {
              const std::string request = "GET /api/v1/status HTTP/1.1\r\nHost: x\r\nX-Slow: ";
              for (std::size_t i = 0; !stop; ++i) {
                for (const int fd : slow) {
                  (void)::send(fd, &request[std::min(i, request.size() - 1)], 1, MSG_NOSIGNAL);
                }
                std::this_thread::sleep_for(200ms);
              }
            })};
  std::this_thread::sleep_for(500ms);
  // Ordinary clients are answered meanwhile, each at once.
  double worst_s = 0.0;
  for (int i = 0; i < 20; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    auto c = client();
    c.set_read_timeout(3, 0);
    auto res = c.Get("/api/v1/status");
    worst_s = std::max(
        worst_s, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    ASSERT_TRUE(res) << "request " << i << " got no answer with 48 slow and idle connections open";
    EXPECT_EQ(res->status, 200);
    std::this_thread::sleep_for(100ms);
  }
  timing.expect(worst_s < 1.0, "every status answered within 1 s (worst " +
                                   std::to_string(worst_s * 1000.0) + " ms)");
  stop = true;
  trickle.thread.join();
  for (const int fd : slow) {
    ::close(fd);
  }
  for (const int fd : idle) {
    ::close(fd);
  }
  const json status = get_json("/api/v1/status");
  EXPECT_EQ(status.at("mode"), "pid");
  // The loop kept its period. Its own work stays far inside it; a late wake-up is the machine's
  // when a thread beside it woke as late (6 runs with cyclictest beside: the one with overruns,
  // 7 of them after a 17.6 ms wake-up, had cyclictest wake 19.8 and 22.5 ms late on both CPUs).
  const int overruns = status.at("loop").at("overruns").get<int>() - overruns_before;
  std::cout << "[          ] worst answer " << worst_s * 1000.0 << " ms, " << overruns_before
            << " overruns before the connections, wake-up max "
            << status.at("loop").at("wakeup_latency_us").at("max") << " us, compute max "
            << status.at("loop").at("compute_time_us").at("max") << " us, missed "
            << status.at("loop").at("missed_periods") << "\n";
  // The loop's own work: almost every period far inside it, and the longest one no longer than
  // half a period beyond what the machine itself stalled a thread (a CI run's compute max was
  // 10.1 ms while the watch saw a 28.6 ms stall; PID's work is 10-30 us).
  const json& compute = status.at("loop").at("compute_time_us");
  timing.expect(compute.at("p99").get<double>() < 2000.0,
                "compute p99 under 2 ms: " + compute.dump());
  timing.expect(
      compute.at("max").get<double>() < 5000.0 + timing.machine().worst_lost_ms() * 1000.0,
      "compute max under 5 ms + what the machine lost: " + compute.dump());
  timing.expect_overruns_at_most(overruns, 0);
  QBEAM_TIMING_VERDICT(timing);
}

TEST_F(Api, TheLoopKeepsItsPeriodWhileTheApiIsHammered) {
  test::TimingJudge timing(0.009);
  start({"--set", "learn.period_s=0.01"});
  ASSERT_EQ(send("POST", "/api/v1/trials", json{{"trials", 1000}})->status, 202);
  const json before = get_json("/api/v1/status");
  // A bounded load: 4 clients for 5 s (≤ 1000 requests/s each), every read route and a stream.
  std::atomic<long> answered{0};
  std::atomic<long> failed{0};
  const auto until = std::chrono::steady_clock::now() + 5s;
  std::vector<std::thread> clients;
  clients.reserve(4);
  const std::vector<std::string> paths{"/api/v1/status", "/api/v1/q",         "/api/v1/policy",
                                       "/api/v1/trials", "/api/v1/telemetry", "/metrics"};
  for (int i = 0; i < 4; ++i) {
    clients.emplace_back([&, i] {
      auto c = client();
      c.set_keep_alive(true);
      auto k = static_cast<std::size_t>(i);
      while (std::chrono::steady_clock::now() < until) {
        auto res = c.Get(paths[k++ % paths.size()]);
        (res && res->status == 200 ? answered : failed)++;
        if (!res) {
          std::cout << "[          ] failed: " << httplib::to_string(res.error()) << "\n";
        }
        std::this_thread::sleep_for(1ms);  // bounded: at most about 1000 requests/s per client
      }
    });
  }
  SseReader reader;
  auto stream = client().Get("/api/v1/telemetry/stream", [&](const char* d, std::size_t n) {
    reader.feed(d, n);
    return std::chrono::steady_clock::now() < until;
  });
  for (auto& t : clients) {
    t.join();
  }
  const json after = get_json("/api/v1/status");
  std::cout << "[          ] " << answered.load() << " requests answered in 5 s, " << failed.load()
            << " failed; loop periods " << before.at("loop").at("periods") << " -> "
            << after.at("loop").at("periods") << ", wake-up p99 "
            << after.at("loop").at("wakeup_latency_us").at("p99") << " us, max "
            << after.at("loop").at("wakeup_latency_us").at("max") << " us; compute max "
            << after.at("loop").at("compute_time_us").at("max") << " us\n";
  EXPECT_GT(answered.load(), 100);
  EXPECT_EQ(failed.load(), 0);
  timing.expect_overruns_at_most(after.at("loop").at("overruns").get<long>(), 0);
  EXPECT_EQ(after.at("loop").at("telemetry_drops"), 0);
  EXPECT_TRUE(after.at("learning").at("active").get<bool>());
  for (std::size_t i = 1; i < reader.ids.size(); ++i) {
    ASSERT_EQ(reader.ids[i], reader.ids[i - 1] + 1);
  }
  QBEAM_TIMING_VERDICT(timing);
}

TEST_F(Api, TheRootServesAPageAndTheOpenApiDocument) {
  start({"--web-dir", (dir_ / "no-such-dir").string()});
  auto res = client().Get("/");
  ASSERT_EQ(res->status, 200);
  EXPECT_NE(res->body.find("/api/v1/status"), std::string::npos);
  const json doc = get_json("/api/v1/openapi.json");
  EXPECT_EQ(doc.at("openapi"), "3.0.3");
  EXPECT_TRUE(doc.at("paths").contains("/api/v1/telemetry/stream"));
}

TEST_F(Api, StaticFilesComeOnlyFromTheWebDirectory) {
  std::filesystem::create_directories(dir_ / "web");
  std::ofstream(dir_ / "web" / "index.html") << "<html>dashboard</html>";
  std::ofstream(dir_ / "secret.txt") << "secret";
  start({"--web-dir", (dir_ / "web").string()});
  auto res = client().Get("/");
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "<html>dashboard</html>");
  for (const char* path : {"/../secret.txt", "/%2e%2e/secret.txt", "/..%2fsecret.txt"}) {
    res = client().Get(path);
    ASSERT_TRUE(res);
    EXPECT_NE(res->status, 200) << path;
    EXPECT_EQ(res->body.find("secret"), std::string::npos) << path;
  }
}

TEST_F(Api, EvaluateGivesEachControllersStepResponseAndMetrics) {
  start();
  auto res = send("POST", "/api/v1/evaluate", nullptr);
  ASSERT_EQ(res->status, 200) << res->body;
  json e = json::parse(res->body);
  EXPECT_DOUBLE_EQ(e.at("start_cm").get<double>(), 5.0);
  EXPECT_EQ(e.at("goal_band_cm"), json({16.0, 24.0}));
  ASSERT_EQ(e.at("controllers").size(), 2U);  // nothing learned yet: the baselines only
  for (const auto& c : e.at("controllers")) {
    EXPECT_TRUE(c.at("goal_band").at("settled").get<bool>()) << c.at("name");
    // The baselines hold the simulated ball itself in the tight band, from 5 cm, on no end stop.
    EXPECT_TRUE(c.at("ball_band").at("settled").get<bool>()) << c.at("name");
    EXPECT_FALSE(c.at("reached_end_stop").get<bool>()) << c.at("name");
    EXPECT_EQ(c.at("response").at("t_s").size(), c.at("response").at("position_cm").size());
    EXPECT_EQ(c.at("response").at("t_s").size(), 120U);  // eval.iterations
  }
  res = send("POST", "/api/v1/evaluate", json{{"start_cm", 15}});
  ASSERT_EQ(res->status, 200);
  EXPECT_DOUBLE_EQ(json::parse(res->body).at("start_cm").get<double>(), 15.0);
  res = send("POST", "/api/v1/evaluate", json{{"start_cm", 400}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("start_cm"), std::string::npos);
}

TEST_F(Api, TheRemoteExperimentExampleCollectsSessionsAsCsv) {
  start({"--sim-speed", "400"});
  const std::string out = (dir_ / "sessions.csv").string();
  const std::string here = "http://127.0.0.1:" + std::to_string(port_);
  // The example against `url` with `args`, writing `out`; what it prints goes to dir_/`log`.
  const auto example = [&](const std::string& url, const std::string& args,
                           const std::string& log) {
    const std::string command = "python3 " + test::source_dir() +
                                "/examples/remote_experiment.py --url " + url + " " + args +
                                " --out " + out + " > " + (dir_ / log).string() + " 2>&1";
    return std::system(command.c_str());  // NOLINT(cert-env33-c): the example under test
  };
  ASSERT_EQ(
      example(here, "--seeds 3,4 --trials 2 --max-iterations 100 --poll-s 0.1", "example.log"), 0)
      << test::slurp(dir_ / "example.log");
  std::istringstream csv(test::slurp(out));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "seed,session,round,trial,iterations,ended,return,start_cm,gate_chosen");
  std::vector<std::string> seeds;
  while (std::getline(csv, line)) {
    seeds.push_back(line.substr(0, line.find(',')));
    // Which controller the gate chose at the end of the seed's learning: two trials of 100
    // iterations pass it rarely, so the fallback or a learned one, never nothing.
    const std::string chosen = line.substr(line.rfind(',') + 1);
    EXPECT_TRUE(chosen == "lqr" || chosen == "network" || chosen == "tabular") << line;
    EXPECT_EQ(line.substr(line.find(',', line.find(',') + 1) + 1, 2), "1,") << line;  // round 1
  }
  EXPECT_EQ(seeds, (std::vector<std::string>{"3", "3", "4", "4"}));
  EXPECT_NE(test::slurp(dir_ / "example.log").find("seed 4:"), std::string::npos);
  // An unreachable daemon is a clear one-line error and exit 1.
  EXPECT_NE(example("http://127.0.0.1:1", "", "bad.log"), 0);
  EXPECT_NE(test::slurp(dir_ / "bad.log").find("cannot reach"), std::string::npos);
  const std::string kept = test::slurp(out);
  EXPECT_NE(kept.find("\n4,"), std::string::npos) << "a failed run left the earlier CSV as it was";
  // In safe it changes nothing: Q keeps its visits, the CSV its sessions.
  ASSERT_EQ(send("POST", "/api/v1/estop", nullptr)->status, 200);
  EXPECT_NE(example(here, "--seeds 5", "safe.log"), 0);
  EXPECT_NE(test::slurp(dir_ / "safe.log").find("in safe (estop)"), std::string::npos)
      << test::slurp(dir_ / "safe.log");
  EXPECT_EQ(test::slurp(out), kept);
  const long visits = test::total_visits(get_json("/api/v1/q"));
  EXPECT_GT(visits, 0) << "Q was not deleted";
  // --fresh-q empties Q before the seed: what it holds after is one trial's.
  ASSERT_EQ(send("POST", "/api/v1/fault/reset", nullptr)->status, 200);
  ASSERT_EQ(
      example(here, "--seeds 6 --trials 1 --max-iterations 50 --poll-s 0.1 --fresh-q", "fresh.log"),
      0)
      << test::slurp(dir_ / "fresh.log");
  const long fresh_visits = test::total_visits(get_json("/api/v1/q"));
  EXPECT_LE(fresh_visits, 50);
  EXPECT_GT(fresh_visits, 0);
}

}  // namespace
}  // namespace qbeam

namespace qbeam {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Api = test::ApiTest;

/// Whether process `pid` has `device` open.
bool holds_open(pid_t pid, const std::string& device) {
  std::error_code ec;
  for (const auto& fd : fs::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec)) {
    std::error_code link_ec;
    if (fs::read_symlink(fd.path(), link_ec) == device) {
      return true;
    }
  }
  return false;
}

TEST_F(Api, ThePmQosRequestIsHeldForTheDaemonsLifeAndReported) {
  start();
  const json pm = get_json("/api/v1/status").at("loop").at("pm_qos");
  auto metrics = client().Get("/metrics");
  ASSERT_TRUE(metrics);
  if (::access("/dev/cpu_dma_latency", W_OK) != 0) {
    // Without the privilege: one warning, carried on, and said so.
    EXPECT_FALSE(pm.at("held").get<bool>());
    EXPECT_NE(pm.at("error").get<std::string>().find("/dev/cpu_dma_latency"), std::string::npos);
    EXPECT_NE(daemon_.log().find("PM QoS not held"), std::string::npos) << daemon_.log();
    GTEST_SKIP() << "cannot open /dev/cpu_dma_latency here: " << pm.dump();
  }
  EXPECT_TRUE(pm.at("held").get<bool>()) << pm.dump();
  EXPECT_EQ(pm.at("cpu_dma_latency_us"), 0);
  EXPECT_TRUE(holds_open(daemon_.pid(), "/dev/cpu_dma_latency"));
  EXPECT_NE(metrics->body.find("qbeam_pm_qos_held 1"), std::string::npos);
  EXPECT_NE(metrics->body.find("qbeam_cpu_dma_latency_seconds 0"), std::string::npos);
  EXPECT_EQ(daemon_.stop(), 0);

  std::filesystem::remove(dir_ / "stderr");
  start({"--set", "serve.cpu_dma_latency_us=-1"});
  const json off = get_json("/api/v1/status").at("loop").at("pm_qos");
  EXPECT_FALSE(off.at("held").get<bool>());
  EXPECT_FALSE(holds_open(daemon_.pid(), "/dev/cpu_dma_latency"));
  EXPECT_EQ(daemon_.log().find("PM QoS not held"), std::string::npos) << daemon_.log();
}

}  // namespace
}  // namespace qbeam
