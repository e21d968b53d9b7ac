// The real qbeamd on the Firmata plant, driving a board on a pseudo-terminal: learning, control,
// faults and calibration through the same serial code path real hardware takes. Each test runs on
// the fake Uno and on the emulated Uno running the real StandardFirmata 2.4.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>
#include <thread>

// Eigen (behind the fake's plant model) before httplib, whose system headers define macros that
// break Eigen's.
#include "support/fake_arduino.hpp"
#include "uno/emulated_uno.hpp"
// (keep this order)
#include "support/api_fixture.hpp"
#include "support/timing_judge.hpp"

namespace qbeam {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

class RigTest : public test::ApiTest {
 protected:
  void start_on_rig(test::Board& board, std::vector<std::string> extra = {}) {
    board.link_at(dir_ / "arduino");
    std::vector<std::string> args{"--plant",  "firmata",
                                  "--serial", (dir_ / "arduino").string(),
                                  "--set",    "learn.period_s=0.02",
                                  "--set",    "rig.reconnect_min_s=0.05",
                                  "--set",    "rig.reconnect_max_s=0.2"};
    if (dynamic_cast<test::FakeArduino*>(&board) != nullptr) {
      // The fake announces itself in 0.3 s; the real firmware takes 2.9 s after the reset, within
      // the default 5 s.
      args.insert(args.end(), {"--set", "rig.banner_timeout_s=1"});
    }
    // No test here is about how soon a silent board is noticed (FirmataPlantTest is, and the
    // pulled cable is a hangup, not a timeout). The daemon's default, 3 periods (60 ms), is a gap
    // a loaded machine makes without any fault of the link: CI latched no_sample once in the
    // middle of a trial while the loop woke up to 28 ms late. ThreadSanitizer slows the daemon
    // and the board alike, so it waits longer still.
#if defined(QBEAM_TSAN)
    args.insert(args.end(), {"--set", "rig.sample_timeout_periods=25"});
#else
    args.insert(args.end(), {"--set", "rig.sample_timeout_periods=10"});
#endif
    args.insert(args.end(), extra.begin(), extra.end());
    start(args);
  }
  // The link is up and the loop has read the board: the plant's fields are live at each status
  // request, the loop's position is its newest period's (up to a snapshot interval older), so the
  // first status with the link up can still show the position from before the first report.
  json wait_link_up() {
    return wait_status(
        [](const json& s) {
          const json& plant = s.at("plant");
          return plant.at("link") == "up" && plant.at("adc").is_number() &&
                 std::abs(s.at("position_cm").get<double>() -
                          plant.at("position_cm").get<double>()) < 0.5;
        },
        10s);
  }
};

class RigApi : public RigTest, public ::testing::WithParamInterface<test::BoardKind> {
 protected:
  std::unique_ptr<test::Board> board(const test::BoardOptions& options = {}) {
    return test::make_board(GetParam(), options);
  }
};

TEST_P(RigApi, LearnsAndControlsThroughTheSerialPath) {
  const auto rig = board();
  test::Board& board = *rig;
  start_on_rig(board);
  const json up = wait_link_up();
  EXPECT_EQ(up.at("plant").at("kind"), "firmata");
  EXPECT_EQ(up.at("plant").at("backend"), "termios");
  EXPECT_EQ(up.at("plant").at("board").at("firmware"), "StandardFirmata.ino");
  EXPECT_NEAR(up.at("position_cm").get<double>(), 10.0, 1.0);  // where the fake's ball rests

  auto res =
      send("POST", "/api/v1/trials",
           json{{"trials", 3}, {"max_iterations", 100}, {"settle_iterations", 5}, {"seed", 3}});
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  const json done = wait_status(
      [](const json& s) { return s.at("learning").at("session").at("state") == "completed"; }, 30s);
  EXPECT_GT(done.at("loop").at("q_updates").get<int>(), 0);
  const json trials = get_json("/api/v1/trials");
  ASSERT_EQ(trials.at("trials").size(), 3U);
  for (const auto& t : trials.at("trials")) {
    const json trial = get_json("/api/v1/trials/" + t.at("id").get<std::string>());
    // The first observation, then one row per iteration.
    EXPECT_EQ(trial.at("trajectory").at("position_cm").size(),
              t.at("iterations").get<std::size_t>() + 1)
        << trial.dump().substr(0, 300);
  }
  EXPECT_GT(board.servo_writes(), 10);  // the learner moved the beam

  // PID holds the ball through garbage on the line.
  res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}, {"setpoint_cm", 20}});
  ASSERT_EQ(res->status, 200) << res->body;
  const int writes = board.servo_writes();
  for (int i = 0; i < 10; ++i) {
    board.inject({0x55, 0xE0, 0x01, 0xF0, 0x71, 0x20});
    std::this_thread::sleep_for(100ms);
  }
  const json after = get_json("/api/v1/status");
  EXPECT_EQ(after.at("mode"), "pid");
  EXPECT_FALSE(after.at("fault").at("latched").get<bool>());
  EXPECT_GE(after.at("plant").at("decode_errors").get<int>(), 10);
  EXPECT_GT(board.servo_writes(), writes);
  auto metrics = client().Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("qbeam_plant_link_up 1"), std::string::npos);
  EXPECT_NE(metrics->body.find("qbeam_serial_connects_total 1"), std::string::npos);
  EXPECT_EQ(daemon_.stop(), 0);
  // Levelled at shutdown: the daemon exits once the level command has left the port; the board
  // shows it at its next servo pulse (every 20 ms), after it has read the message.
  for (int i = 0; i < 25 && std::abs(board.servo_deg() - 90.0) > 0.2; ++i) {
    std::this_thread::sleep_for(20ms);
  }
  EXPECT_NEAR(board.servo_deg(), 90.0, 0.2);
}

TEST_P(RigApi, APulledCableLatchesSafeKeepsWhatWasLearnedAndReconnects) {
  test::TimingJudge timing(0.019);  // the rig's tests run the loop at 20 ms
  const auto rig = board();
  test::Board& board = *rig;
  start_on_rig(board);
  wait_link_up();
  auto res =
      send("POST", "/api/v1/trials", json{{"trials", 1}, {"max_iterations", 60}, {"seed", 2}});
  ASSERT_EQ(res->status, 202) << res->body;
  const json learned = wait_status(
      [](const json& s) {
        return s.at("learning").at("session").at("state") == "completed" ||
               s.at("fault").at("reason") == "no_sample";
      },
      20s);
  // A report gap of 10 periods while the loop learns is what a stalled host makes of the fake
  // board (a thread of this test): the machine's failure, not the link's, when it stalled.
  const bool gap = learned.at("fault").at("reason") == "no_sample";
  timing.expect(!gap, "no 10-period gap in the board's reports (no_sample) while learning");
  if (gap) {
    QBEAM_TIMING_VERDICT(timing);
    return;
  }
  const json q_before = get_json("/api/v1/q");
  res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}});
  ASSERT_EQ(res->status, 200) << res->body;

  board.unplug();
  const json safe = wait_status([](const json& s) { return s.at("mode") == "safe"; }, 2s);
  EXPECT_EQ(safe.at("fault").at("reason"), "hangup") << daemon_.log();
  EXPECT_NE(safe.at("plant").at("link"), "up");
  res = send("POST", "/api/v1/fault/reset", json());
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "plant_fault");
  res = send("PUT", "/api/v1/mode", json{{"mode", "pid"}});
  EXPECT_EQ(res->status, 409);

  board.plug_in();
  board.link_at(dir_ / "arduino");
  const json back = wait_status(
      [](const json& s) {
        return s.at("plant").at("connects") == 2 && s.at("plant").at("link") == "up";
      },
      10s);
  EXPECT_EQ(back.at("mode"), "safe");  // latched until someone resets it
  // The loop kept its period throughout.
  timing.expect_overruns_at_most(back.at("loop").at("overruns").get<long>(), 0);
  res = send("POST", "/api/v1/fault/reset", json());
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(get_json("/api/v1/status").at("mode"), "idle");
  EXPECT_EQ(get_json("/api/v1/q").at("values"), q_before.at("values"));
  EXPECT_EQ(get_json("/api/v1/q").at("visits"), q_before.at("visits"));  // nothing learned is lost
  EXPECT_NE(daemon_.log().find("fault: hangup"), std::string::npos) << daemon_.log();
  QBEAM_TIMING_VERDICT(timing);
}

TEST_P(RigApi, LearnsUnattendedThePlacementCarryingTheBallToEachStart) {
  // Nobody places the ball: before each trial the LQR carries it to the trial's random start and
  // waits until it rests there, then the beam is levelled and the trial starts.
  const auto rig = board();
  test::Board& board = *rig;
  start_on_rig(board,
               {"--set", "learn.placement_rest_s=0.3", "--set", "learn.placement_timeout_s=15",
                "--set", "learn.start_min_cm=8", "--set", "learn.start_max_cm=32"});
  wait_link_up();
  auto res =
      send("POST", "/api/v1/trials",
           json{{"trials", 3}, {"max_iterations", 40}, {"settle_iterations", 5}, {"seed", 4}});
  ASSERT_EQ(res->status, 202) << res->body;
  std::vector<double> targets;
  std::string message;
  const auto deadline = std::chrono::steady_clock::now() + 90s;
  json st;
  while (std::chrono::steady_clock::now() < deadline) {
    st = get_json("/api/v1/status");
    const json& placement = st.at("learning").at("placement");
    if (!placement.is_null() && placement.at("state") == "placing") {
      const double target = placement.at("target_cm").get<double>();
      if (targets.empty() || std::abs(targets.back() - target) > 1e-9) {
        targets.push_back(target);
        message = placement.at("message").get<std::string>();
      }
    }
    if (st.at("learning").at("session").is_object() &&
        st.at("learning").at("session").at("state") == "completed") {
      break;
    }
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_EQ(st.at("learning").at("session").at("state"), "completed") << st.dump();
  EXPECT_NE(message.find("placing the ball at"), std::string::npos) << message;
  const json trials = get_json("/api/v1/trials");
  ASSERT_EQ(trials.at("trials").size(), 3U);
  ASSERT_EQ(targets.size(), 3U);  // each trial's placement seen
  for (std::size_t i = 0; i < 3; ++i) {
    // The trial starts where the placement left the ball: within learn.placement_tolerance_cm.
    EXPECT_NEAR(trials.at("trials")[i].at("start_cm").get<double>(), targets[i], 1.0) << i;
  }
  EXPECT_FALSE(st.at("fault").at("latched").get<bool>());
}

TEST_P(RigApi, ManualPlacementAsksForTheBallAndContinueStartsTheTrial) {
  const auto rig = board();
  test::Board& board = *rig;
  start_on_rig(board, {"--set", "learn.placement=manual"});
  wait_link_up();
  auto res = send("POST", "/api/v1/trials/continue", json());
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "not_learning");
  res = send("POST", "/api/v1/trials",
             json{{"trials", 1}, {"max_iterations", 30}, {"settle_iterations", 5}, {"seed", 5}});
  ASSERT_EQ(res->status, 202) << res->body;
  const json waiting = wait_status(
      [](const json& s) {
        const json& p = s.at("learning").at("placement");
        return !p.is_null() && p.at("state") == "waiting_for_person";
      },
      5s);
  const json& placement = waiting.at("learning").at("placement");
  const double target_cm = placement.at("target_cm").get<double>();
  EXPECT_NE(placement.at("message").get<std::string>().find("put the ball at"), std::string::npos)
      << placement.dump();
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(get_json("/api/v1/status").at("learning").at("iteration"), 0);  // nothing runs
  board.place_ball(target_cm / 100.0);                                      // the person's hand
  std::this_thread::sleep_for(100ms);
  res = send("POST", "/api/v1/trials/continue", json());
  ASSERT_EQ(res->status, 200) << res->body;
  res = send("POST", "/api/v1/trials/continue", json());  // the trial runs (30 periods of 20 ms)
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "not_waiting") << res->body;
  const json done = wait_status(
      [](const json& s) {
        return s.at("learning").at("session").is_object() &&
               s.at("learning").at("session").at("state") == "completed";
      },
      20s);
  const json trials = get_json("/api/v1/trials");
  ASSERT_EQ(trials.at("trials").size(), 1U);
  EXPECT_NEAR(trials.at("trials")[0].at("start_cm").get<double>(), target_cm, 2.0);
  res = send("POST", "/api/v1/trials/continue", json());
  EXPECT_EQ(res->status, 409);
  EXPECT_EQ(error_code(res), "not_learning");
}

TEST_P(RigApi, TheRigStartsLearningOnceItsLinkIsUp) {
  test::BoardOptions options;
  options.fake_boot_delay_s = 1.0;
  const auto rig = board(options);
  test::Board& board = *rig;
  start_on_rig(board, {"--set", "serve.start_mode=learn", "--set", "learn.trials=1", "--set",
                       "learn.max_iterations=50"});
  const json learning =
      wait_status([](const json& s) { return s.at("learning").at("active").get<bool>(); }, 10s);
  EXPECT_EQ(learning.at("plant").at("link"), "up");
  EXPECT_NE(daemon_.log().find("waiting for the plant before entering learn"), std::string::npos)
      << daemon_.log();
}

TEST_P(RigApi, CalibrationIsValidatedPersistedAndApplied) {
  const auto rig = board();
  test::Board& board = *rig;
  start_on_rig(board);
  wait_link_up();
  json c = get_json("/api/v1/calibration");
  EXPECT_EQ(c.at("source"), "default");
  EXPECT_EQ(c.at("plant"), "firmata");
  auto res = send("PUT", "/api/v1/calibration",
                  json{{"adc_points",
                        {{{"adc", 100}, {"position_cm", 0}}, {{"adc", 90}, {"position_cm", 40}}}}});
  ASSERT_EQ(res->status, 400);
  EXPECT_EQ(error_code(res), "invalid_calibration");
  EXPECT_NE(res->body.find("adc_points[1].adc"), std::string::npos) << res->body;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "state" / "calibration.json"));
  // The rail spans 0–1023 over 0–20 cm: the ball at 10 cm now reads as 5 cm.
  const json good{
      {"adc_points", {{{"adc", 0}, {"position_cm", 0}}, {{"adc", 1023}, {"position_cm", 20}}}},
      {"servo", {{"level_deg", 85}}}};
  res = send("PUT", "/api/v1/calibration", good);
  ASSERT_EQ(res->status, 200) << res->body;
  wait_status([](const json& s) { return std::abs(s.at("position_cm").get<double>() - 5.0) < 0.7; },
              3s);
  std::this_thread::sleep_for(200ms);
  EXPECT_NEAR(board.servo_deg(), 85.0, 0.2);  // idle holds the beam at the new level
  const json saved = json::parse(test::slurp(dir_ / "state" / "calibration.json"));
  EXPECT_EQ(saved.at("servo").at("level_deg"), 85);
  EXPECT_EQ(daemon_.stop(), 0);

  // A corrupt file stops the rig's daemon at start (a wrong map would move the beam wrong).
  { std::ofstream(dir_ / "state" / "calibration.json") << R"({"adc_points": [{"adc": 5}]})"; }
  test::DaemonProcess again;
  again.start({"serve", "--plant", "firmata", "--serial", (dir_ / "arduino").string(), "--http",
               "off", "--state-dir", (dir_ / "state").string()},
              dir_ / "again.log");
  EXPECT_EQ(again.wait_exit(10s), 2);
  EXPECT_NE(again.log().find("calibration.json"), std::string::npos) << again.log();
}

TEST_P(RigApi, SigtermLevelsTheBeamBeforeTheDaemonExits) {
  // At the paper's period (0.3192 s, longer than the 0.2 s shutdown used to wait): manual -5°,
  // then SIGTERM; the last servo command the board received is level, every run. On the emulated
  // Uno, the servo's last pulses are level.
#if defined(QBEAM_ASAN) || defined(QBEAM_TSAN)
  const int runs = GetParam() == test::BoardKind::fake ? 8 : 2;  // 2-4 times longer per run
#else
  const int runs = GetParam() == test::BoardKind::fake ? 20 : 4;  // the Uno boots in 2.9 s
#endif
  int levelled = 0;
  for (int run = 0; run < runs; ++run) {
    const auto rig = board();
    test::Board& board = *rig;
    start_on_rig(board, {"--set", "learn.period_s=0.3192"});
    wait_link_up();
    auto res = send("PUT", "/api/v1/mode", json{{"mode", "manual"}, {"angle_deg", -5}});
    ASSERT_EQ(res->status, 200) << res->body;
    const auto deadline = std::chrono::steady_clock::now() + 2s;
    while (std::abs(board.servo_deg() - 90.0) < 1.0 &&
           std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(5ms);
    }
    ASSERT_GT(std::abs(board.servo_deg() - 90.0), 1.0) << "the beam never tilted";
    ASSERT_EQ(daemon_.stop(), 0) << daemon_.log();
    std::this_thread::sleep_for(60ms);  // the emulated servo's next pulses (every 20 ms)
    levelled += std::abs(board.servo_deg() - 90.0) < 0.2 ? 1 : 0;
    std::filesystem::remove(dir_ / "stderr");
  }
  EXPECT_EQ(levelled, runs);
}

TEST_P(RigApi, ASecondProgramOnThePortIsRefusedAndToldWhoHasIt) {
  // As root TIOCEXCL does not keep a second opener out; the advisory lock does.
  const auto rig = board();
  test::Board& board = *rig;
  start_on_rig(board);
  wait_link_up();
  test::DaemonProcess second;
  second.start({"calibrate", "--serial", (dir_ / "arduino").string(), "--state-dir",
                (dir_ / "other").string()},
               dir_ / "second.log");
  EXPECT_NE(second.wait_exit(10s), 0);
  EXPECT_NE(second.log().find("in use by pid " + std::to_string(daemon_.pid())), std::string::npos)
      << second.log();
  // The daemon kept its link: nothing reconfigured or flushed its port.
  std::this_thread::sleep_for(300ms);
  const json st = get_json("/api/v1/status");
  EXPECT_EQ(st.at("plant").at("link"), "up");
  EXPECT_EQ(st.at("mode"), "idle");
  EXPECT_FALSE(st.at("fault").at("latched").get<bool>());
}

TEST_P(RigApi, ABoardThatDoesNotResetOnOpenIsAskedWhoItIs) {
  // An Uno with its auto-reset cut (or a clone without): it booted at power-up and announced
  // itself to nobody; opening the port says nothing. The daemon asks, and drives it.
  test::BoardOptions options;
  options.resets_on_open = false;
  const auto rig = board(options);
  test::Board& board = *rig;
  std::this_thread::sleep_for(3500ms);  // powered up and booted (the Uno's sketch in 2.9 s)
  start_on_rig(board, {"--set", "rig.banner_timeout_s=0.5"});
  const json up = wait_link_up();
  EXPECT_FALSE(up.at("plant").at("board").at("announced").get<bool>());
  EXPECT_EQ(up.at("plant").at("board").at("firmware"), "StandardFirmata.ino");
  EXPECT_EQ(up.at("plant").at("connects"), 1);
  auto res = send("PUT", "/api/v1/mode", json{{"mode", "manual"}, {"angle_deg", 5}});
  ASSERT_EQ(res->status, 200) << res->body;
  std::this_thread::sleep_for(200ms);
  EXPECT_NEAR(board.servo_deg(), 95.0, 0.2);
}

INSTANTIATE_TEST_SUITE_P(Boards, RigApi,
                         ::testing::Values(test::BoardKind::fake, test::BoardKind::uno),
                         [](const auto& param_info) { return test::board_name(param_info.param); });

using UnoRig = RigTest;

TEST_F(UnoRig, TheFirmwareAnnouncesReportsEvery10msAndPulsesAsTheCalibrationPredicts) {
  // What only the real firmware can show: its banner, the reports on its own 10 ms clock (2.4's
  // minimum), and the servo pulses on D9, measured in CPU cycles, against the calibration.
  const auto rig = test::make_board(test::BoardKind::uno);
  auto& uno = dynamic_cast<test::EmulatedUno&>(*rig);
  start_on_rig(uno);
  const json up = wait_link_up();
  const json& board = up.at("plant").at("board");
  EXPECT_EQ(board.at("firmware"), "StandardFirmata.ino");
  EXPECT_EQ(board.at("firmware_version"), "2.4");
  EXPECT_EQ(board.at("protocol_version"), "2.4");
  EXPECT_EQ(board.at("sampling_interval_ms"), 10.0);
  const std::vector<std::uint8_t> boot = uno.boot_output();
  ASSERT_GE(boot.size(), 3U);
  EXPECT_EQ(boot[0], 0xF9);  // REPORT_VERSION 2.4, then the firmware's name
  EXPECT_EQ(boot[1], 2);
  EXPECT_EQ(boot[2], 4);
  // millis() on a 16 MHz Uno ticks every 1.024 ms and skips a count every 42 ticks: each
  // interval is 9 to 11 of its ticks, 10 ms on average.
  uno.clear_report_intervals();
  const double from_s = uno.emulated_s();
  std::this_thread::sleep_for(1s);
  const auto intervals = uno.report_intervals();
  const double window_ms = (uno.emulated_s() - from_s) * 1000.0;
  EXPECT_GT(window_ms, 500.0);
  EXPECT_NEAR(static_cast<double>(intervals.count), window_ms / 10.0, 2.0);
  EXPECT_NEAR(intervals.mean_ms(), 10.0, 0.05);
  EXPECT_GE(intervals.min_ms, 9.0);
  EXPECT_LE(intervals.max_ms, 11.3);

  // Noise inside a report, between its data bytes (the fake injects only between messages): a
  // data byte there makes a 14-bit value no 10-bit converter reads, which the daemon drops as a
  // decode error. It once took it for a ball 4 m down the beam and latched out_of_range.
  const long decode_errors = up.at("plant").at("decode_errors").get<long>();
  for (int i = 0; i < 10; ++i) {
    uno.inject_inside_report({0x55});
    std::this_thread::sleep_for(50ms);
  }
  const json noisy = get_json("/api/v1/status");
  EXPECT_FALSE(noisy.at("fault").at("latched").get<bool>()) << noisy.at("fault").dump();
  EXPECT_EQ(noisy.at("mode"), "idle");
  EXPECT_GE(noisy.at("plant").at("decode_errors").get<long>() - decode_errors, 10);

  uno.hold_ball(0.20);  // kept in the middle while the beam tilts
  const json c = get_json("/api/v1/calibration");
  const json& servo = c.at("calibration").at("servo");
  for (const double angle_deg : {0.0, -10.0, 7.5, 15.0, -20.0}) {
    auto res = send("PUT", "/api/v1/mode", json{{"mode", "manual"}, {"angle_deg", angle_deg}});
    ASSERT_EQ(res->status, 200) << res->body;
    std::this_thread::sleep_for(150ms);  // the servo's pulses come every 20 ms
    const double servo_deg =
        servo.at("level_deg").get<double>() +
        servo.at("sign").get<double>() * servo.at("deg_per_beam_deg").get<double>() * angle_deg;
    const double predicted_us =
        servo.at("pulse_min_us").get<double>() +
        (servo.at("pulse_max_us").get<double>() - servo.at("pulse_min_us").get<double>()) *
            servo_deg / 180.0;
    EXPECT_NEAR(uno.servo_pulse_us(), predicted_us, 2.0) << "beam at " << angle_deg << " deg";
    std::cout << "beam " << angle_deg << " deg: D9 pulse " << uno.servo_pulse_us()
              << " us, the calibration predicts " << predicted_us << " us\n";
  }
  EXPECT_GT(uno.servo_pulses(), 20);
  RecordProperty("time_ratio", std::to_string(uno.time_ratio()));
  std::cout << "emulated Uno: " << uno.emulated_s() << " s at " << uno.time_ratio()
            << "x real time possible\n";
}

using RigOptions = test::ApiTest;

TEST_F(RigOptions, BadRigOptionsAreRefusedAtStart) {
  test::DaemonProcess d;
  d.start({"serve", "--plant", "firmata", "--http", "off", "--state-dir", (dir_ / "s").string()},
          dir_ / "a.log");
  EXPECT_EQ(d.wait_exit(10s), 2);
  EXPECT_NE(d.log().find("--serial"), std::string::npos) << d.log();
  test::DaemonProcess e;
  e.start({"serve", "--plant", "arduino", "--http", "off"}, dir_ / "b.log");
  EXPECT_EQ(e.wait_exit(10s), 2);
  EXPECT_NE(e.log().find("is not one of sim, firmata"), std::string::npos) << e.log();
  test::DaemonProcess f;
  f.start({"serve", "--plant", "firmata", "--serial", "/dev/null", "--sim-speed", "10", "--http",
           "off"},
          dir_ / "c.log");
  EXPECT_EQ(f.wait_exit(10s), 2);
  EXPECT_NE(f.log().find("real time"), std::string::npos) << f.log();
}

}  // namespace
}  // namespace qbeam
