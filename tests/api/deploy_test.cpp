// Learn in simulation, deploy on the rig: qbeamd experiment on a rig's plant profile, then
// qbeamd deploy into the real daemon driving a board on a pseudo-terminal (the fake Uno and the
// emulated Uno running the real StandardFirmata), each upload tested by that daemon's gate.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <thread>

// Eigen (behind the boards' plant model) before httplib, whose system headers define macros that
// break Eigen's.
#include "qbeam/core/experiment_config.hpp"
#include "support/board.hpp"
// (keep this order)
#include "support/api_fixture.hpp"
#include "support/qbeamd_command.hpp"

namespace qbeam {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

/// A stickier rig than the default plant: more rolling and breakaway friction, a quicker servo
/// that is slower at full swing. Of seeds 1–10 of the paper's protocol learned on it, 1, 2, 4, 8
/// and 10 pass its gate (both controllers from all 6 starts); the network of 3, 5, 6, 7 and 9
/// does not (3 and 5 fail the tabular controller too).
const std::vector<std::string> kRig{
    "plant.viscous_friction_per_s=5",    "plant.coulomb_friction_cm_s2=14",
    "plant.breakaway_friction_cm_s2=35", "plant.servo_time_constant_s=0.06",
    "plant.servo_rate_limit_deg_s=250",
};
constexpr int kPassingSeed = 4;
constexpr int kFailingSeed = 3;

class Deploy : public test::ApiTest {
 protected:
  void SetUp() override {
    test::ApiTest::SetUp();
    json profile = json::object();
    for (const auto& assignment : kRig) {
      const auto eq = assignment.find('=');
      profile[assignment.substr(0, eq)] = std::stod(assignment.substr(eq + 1));
    }
    profile_ = dir_ / "rig.json";
    std::ofstream(profile_) << profile.dump(2) << "\n";
  }
  /// `qbeamd experiment --preset paper` on the rig's profile, written to dir/learned-SEED.
  std::filesystem::path learn_offline(int seed, const std::string& extra = "") {
    const auto out = dir_ / ("learned-" + std::to_string(seed));
    const test::Outcome run = test::run_qbeamd(
        dir_, "experiment --preset paper --seed " + std::to_string(seed) + " --plant-profile " +
                  profile_.string() + " --out " + out.string() + " " + extra);
    EXPECT_EQ(run.status, 0) << run.err;
    return out;
  }
  test::Outcome deploy(const std::filesystem::path& from, const std::string& extra = "") {
    return test::run_qbeamd(dir_, "deploy " + from.string() + " --to http://127.0.0.1:" +
                                      std::to_string(port_) + " " + extra);
  }
  std::filesystem::path profile_;
};

class DeployOnBoard : public Deploy, public ::testing::WithParamInterface<test::BoardKind> {};

TEST_P(DeployOnBoard, WhatWasLearnedOnTheRigsProfileHoldsTheBallOnTheBoard) {
  const auto learned = learn_offline(kPassingSeed);
  ASSERT_TRUE(std::filesystem::exists(learned / "q.json"));
  ASSERT_TRUE(std::filesystem::exists(learned / "network.json"));

  test::BoardOptions options;
  options.ball_start_m = 0.08;
  ASSERT_FALSE(experiment_params().apply(options.config, kRig)) << "the rig's keys";
  const auto board = test::make_board(GetParam(), options);
  board->link_at(dir_ / "arduino");
  // The rig's daemon at the paper's period, its gate on the rig's profile.
  start({"--plant", "firmata", "--serial", (dir_ / "arduino").string(), "--plant-profile",
         profile_.string()});
  wait_status([](const json& s) { return s.at("plant").at("link") == "up"; }, 10s);

  const auto deployed = std::chrono::steady_clock::now();
  const test::Outcome run = deploy(learned);
  ASSERT_EQ(run.status, 0) << run.out << run.err;
  EXPECT_NE(
      run.out.find("tabular passed the gate on the daemon's plant model (settled from 6 of 6"),
      std::string::npos)
      << run.out;
  EXPECT_NE(
      run.out.find("network passed the gate on the daemon's plant model (settled from 6 of 6"),
      std::string::npos)
      << run.out;
  EXPECT_NE(run.out.find("mode: network"), std::string::npos) << run.out;
  const json status = get_json("/api/v1/status");
  EXPECT_EQ(status.at("mode"), "network");
  const json& tests = status.at("learning").at("gate").at("tests");
  ASSERT_EQ(tests.size(), 2U) << tests.dump();
  EXPECT_EQ(tests[1].at("source"), "PUT /network");

  // The network carries the ball from 8 cm into the goal state (16-24 cm) and holds it there:
  // the board's own ball, not what the daemon reports.
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  auto inside_since = std::chrono::steady_clock::time_point::max();
  while (std::chrono::steady_clock::now() < deadline) {
    const double x_cm = board->position_m() * 100.0;
    const auto now = std::chrono::steady_clock::now();
    if (std::abs(x_cm - 20.0) < 4.0) {
      inside_since = std::min(inside_since, now);
      if (now - inside_since > 5s) {
        break;
      }
    } else {
      inside_since = std::chrono::steady_clock::time_point::max();
    }
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_NE(inside_since, std::chrono::steady_clock::time_point::max())
      << "the ball is at " << board->position_m() * 100.0 << " cm";
  std::cout << "the ball entered the goal state for good "
            << std::chrono::duration<double>(inside_since - deployed).count()
            << " s after qbeamd deploy started\n";
  EXPECT_GT(std::chrono::steady_clock::now() - inside_since, 5s);
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "network");
}

INSTANTIATE_TEST_SUITE_P(Boards, DeployOnBoard,
                         ::testing::Values(test::BoardKind::fake, test::BoardKind::uno),
                         [](const auto& param_info) { return test::board_name(param_info.param); });

TEST_F(Deploy, AControllerThatFailsTheRigsGateIsInstalledButDoesNotDrive) {
  start({"--plant-profile", profile_.string()});
  const auto failing = learn_offline(kFailingSeed);
  test::Outcome run = deploy(failing);
  EXPECT_EQ(run.status, 1) << run.out << run.err;
  EXPECT_NE(run.out.find("network FAILED the gate on the daemon's plant model"), std::string::npos)
      << run.out;
  EXPECT_NE(run.out.find("mode: not switched to network: it failed the gate"), std::string::npos)
      << run.out;
  // The daemon was idle, its ball at an end stop: the gate's fallback holds it instead.
  EXPECT_NE(run.out.find("; the daemon's fallback (serve.gate_fallback) lqr holds the ball "
                         "instead"),
            std::string::npos)
      << run.out;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "lqr");
  auto res = send("PUT", "/api/v1/mode", json{{"mode", "network"}});
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "gate_failed");

  // A controller that passes drives; one that fails then takes its place and the fallback
  // holds the ball instead, from the same request.
  run = deploy(learn_offline(kPassingSeed));
  ASSERT_EQ(run.status, 0) << run.out << run.err;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "network");
  run = deploy(failing, "--mode none");
  EXPECT_EQ(run.status, 0) << run.out << run.err;
  EXPECT_NE(run.out.find("it was driving, so lqr holds the ball"), std::string::npos) << run.out;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "lqr");
  EXPECT_NE(daemon_.log().find("gate: network (PUT /network) FAILED"), std::string::npos);
}

// A rig whose calibration lowered its angle limit (servo.beam_limit_deg 19.9): a table learned on
// the profile that says so is on the daemon's grid; one learned on the default ±20° is refused
// with the limit and where it comes from.
TEST_F(Deploy, ATableLearnedOnTheRigsAngleLimitIsOnItsGridAndAnotherIsToldWhy) {
  auto profile = nlohmann::json::parse(std::ifstream(profile_));
  profile["plant.angle_limit_deg"] = 19.9;  // as qbeamd identify writes it for such a rig
  const auto limited = dir_ / "limited.json";
  std::ofstream(limited) << profile.dump(2) << "\n";
  start({"--plant-profile", limited.string()});
  const auto offline = dir_ / "limited-offline";
  const test::Outcome learned = test::run_qbeamd(
      dir_, "experiment --preset paper --seed " + std::to_string(kPassingSeed) +
                " --plant-profile " + limited.string() + " --out " + offline.string());
  ASSERT_EQ(learned.status, 0) << learned.err;
  const auto q = nlohmann::json::parse(std::ifstream(offline / "q.json"));
  EXPECT_DOUBLE_EQ(q.at("action_angles_deg").front().get<double>(), -19.9);
  EXPECT_DOUBLE_EQ(q.at("action_angles_deg").back().get<double>(), 19.9);
  test::Outcome run = deploy(offline, "--mode none");
  EXPECT_EQ(run.err.find("invalid_q"), std::string::npos) << run.err;

  run = deploy(learn_offline(kPassingSeed), "--mode none");  // the profile without the limit
  EXPECT_EQ(run.status, 1);
  EXPECT_NE(run.err.find("400 invalid_q: action_angles_deg[0]: -20.0; this daemon's is -19.9"),
            std::string::npos)
      << run.err;
  EXPECT_NE(run.err.find("its angle limit, ±19.9 deg (plant.angle_limit_deg, or the rig's "
                         "calibration.json servo.beam_limit_deg if smaller): learn on the rig's "
                         "profile"),
            std::string::npos)
      << run.err;
}

TEST_F(Deploy, ATableOfAnotherPeriodOrNoFilesOrNoDaemonAreNamed) {
  start({"--plant-profile", profile_.string()});
  test::Outcome run = deploy(learn_offline(kPassingSeed, "--set learn.period_s=0.1"));
  EXPECT_EQ(run.status, 1);
  EXPECT_EQ(run.err,
            "qbeamd: error: PUT /api/v1/q: 400 invalid_q: period_s: the table was learned at "
            "0.1 s; this daemon's period is 0.3192 s (learn.period_s)\n");

  std::filesystem::create_directories(dir_ / "empty");
  run = deploy(dir_ / "empty");
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("holds neither q.json nor network.json"), std::string::npos) << run.err;

  const auto learned = learn_offline(kPassingSeed);
  run = test::run_qbeamd(dir_, "deploy " + learned.string() + " --to http://127.0.0.1:1");
  EXPECT_EQ(run.status, 1);
  EXPECT_NE(run.err.find("PUT /api/v1/q: no answer from http://127.0.0.1:1"), std::string::npos)
      << run.err;

  std::ofstream(learned / "network.json") << "{\"format\": ";
  run = deploy(learned);
  EXPECT_EQ(run.status, 2);
  EXPECT_NE(run.err.find("network.json: not JSON"), std::string::npos) << run.err;
}

}  // namespace
}  // namespace qbeam
