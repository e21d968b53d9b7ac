// qbeamd commission: from a board nobody tuned for to a learned controller holding its ball, with
// nobody touching it. On the fake Uno and on the emulated Uno (the real StandardFirmata, with a
// bench rig's play, dead band, bowed rail and wiper dropouts), each behind a plant unlike the
// default one, the ball starting at the 40 cm end stop where calibration leaves it, and a linkage
// the calibration does not know (it has the default 1:1 with the level at 90°); then the rig's
// daemon started as a person would start it, which must run on the commissioned model and
// calibration and resume with what was learned.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "qbeam/core/experiment_config.hpp"
#include "support/api_fixture.hpp"
#include "support/board.hpp"
#include "support/daemon_process.hpp"
#include "support/qbeamd_command.hpp"
#include "support/temp_dir.hpp"

namespace qbeam {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

/// Two rigs unlike the default (viscous 4 1/s, rolling 10 and breakaway 28 cm/s^2, a 0.05 s
/// servo at 300 deg/s), each on one board: a lighter, slower-servoed one, and a stickier one
/// with a quicker servo.
const std::vector<std::string> kLightRig{
    "plant.viscous_friction_per_s=2",    "plant.coulomb_friction_cm_s2=6",
    "plant.breakaway_friction_cm_s2=18", "plant.servo_time_constant_s=0.07",
    "plant.servo_rate_limit_deg_s=200",
};
const std::vector<std::string> kStickyRig{
    "plant.viscous_friction_per_s=5",    "plant.coulomb_friction_cm_s2=14",
    "plant.breakaway_friction_cm_s2=35", "plant.servo_time_constant_s=0.06",
    "plant.servo_rate_limit_deg_s=250",
};

class CommissionOnBoard : public test::TempDirTest {
 protected:
  /// `qbeamd commission` on a board of `kind` (the fake Uno behind the light rig, the emulated
  /// one behind the sticky rig with a bench's flaws), then the rig's daemon as a person starts it.
  void commission_and_serve(test::BoardKind kind);
};

/// A bench rig's non-idealities, for the emulated Uno: 1.5 degrees of play between horn and beam,
/// a 4 us servo dead band, a rail 3 % bowed mid-way, and a wiper that loses contact for 4 ms
/// every 2 s on average.
test::BenchFlaws bench_flaws() {
  test::BenchFlaws flaws;
  flaws.backlash_deg = 1.5;
  flaws.deadband_us = 4.0;
  flaws.nonlinearity = 0.03;
  flaws.dropout_every_s = 2.0;
  flaws.dropout_s = 0.004;
  return flaws;
}

/// What calibrate's 16 points record on that bowed rail (a person's part, done before).
json sixteen_point_calibration(double nonlinearity) {
  json points = json::array();
  for (int k = 0; k < 16; ++k) {
    const double fraction = k / 15.0;
    const double read = fraction + nonlinearity * 4.0 * fraction * (1.0 - fraction);
    points.push_back({{"adc", std::round(read * 1023.0)}, {"position_cm", 40.0 * fraction}});
  }
  return json{{"adc_points", points}};
}

void CommissionOnBoard::commission_and_serve(test::BoardKind kind) {
  test::BoardOptions options;
  options.ball_start_m = 0.4;
  const auto& rig = kind == test::BoardKind::fake ? kLightRig : kStickyRig;
  ASSERT_FALSE(experiment_params().apply(options.config, rig)) << "the rig's keys";
  const auto state = dir_ / "state";
  // A 2:1 linkage levelled at 91°, and a 1.25:1 one at 92° behind the flaws: the beam turns half,
  // and four fifths less the play, of what is commanded. A first record that finds it over 25 %
  // off is taken again with the corrected calibration (the fake board's always is).
  options.linkage =
      kind == test::BoardKind::fake ? test::Linkage{2.0, 91.0} : test::Linkage{1.25, 92.0};
  if (kind == test::BoardKind::uno) {
    options.flaws = bench_flaws();
    std::filesystem::create_directories(state);
    std::ofstream(state / "calibration.json")
        << sixteen_point_calibration(options.flaws.nonlinearity).dump(2) << "\n";
  }
  auto board = test::make_board(kind, options);
  const auto port = dir_ / "arduino";
  board->link_at(port);
  const auto started = std::chrono::steady_clock::now();
  const test::Outcome run =
      test::run_qbeamd(dir_, "commission --serial " + port.string() + " --state-dir " +
                                 state.string() + " --seed 3 --hold-s 20");
  const double took_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  std::cout << run.out << run.err;
  ASSERT_EQ(run.status, 0) << run.out << run.err;
  for (const char* said :
       {"step 1 of 4, identify", "the ball rested at the middle after", "linkage corrected",
        "step 2 of 4, learn", "passed the gate on the profile", "step 3 of 4, deploy",
        "passed the gate on the daemon's", "step 4 of 4, verify on the rig",
        "in the goal state after", "commissioned in"}) {
    EXPECT_NE(run.out.find(said), std::string::npos) << said << "\n" << run.out;
  }
  // The first record's fit: how much of each commanded degree the beam turned. Behind the play
  // it varies from run to run (0.67 and 0.83 on the emulated board), so the rule is checked, not
  // one outcome of it.
  const std::string turned = "the beam turned ";
  const auto at = run.out.find(turned);
  ASSERT_NE(at, std::string::npos) << run.out;
  const double first_gain = std::stod(run.out.substr(at + turned.size(), 8));
  const bool recorded_again =
      run.out.find("the record again with the corrected one") != std::string::npos;
  if (std::abs(std::abs(1.0 - first_gain) - 0.25) > 0.001) {  // printed to 0.001
    EXPECT_EQ(recorded_again, std::abs(1.0 - first_gain) > 0.25)
        << "the first record found " << first_gain << "\n"
        << run.out;
  }
  if (kind == test::BoardKind::fake) {
    EXPECT_TRUE(recorded_again) << run.out;
  }
  // calibration.json has the rig's linkage now and its level, the one before kept. The ratio within
  // the fit's 10 % (docs/MODEL.md, "The linkage"); behind 1.5 servo degrees of play, 1.2 of the
  // beam's at 1.25:1, within 35 %: the play takes part of every step, and the fit sees a linkage
  // that turns the beam less, by how much varying from run to run (1.50 in the run this bound was
  // first set on, then 1.21 kept from a first record and 1.58 from a second in two CI runs of
  // 2026-12-25, each commissioning ending held).
  const json calibration = json::parse(std::ifstream(state / "calibration.json")).at("servo");
  const double ratio_share = kind == test::BoardKind::fake ? 0.1 : 0.35;
  EXPECT_NEAR(calibration.at("deg_per_beam_deg").get<double>(),
              options.linkage.servo_deg_per_beam_deg,
              ratio_share * options.linkage.servo_deg_per_beam_deg);
  EXPECT_NEAR(calibration.at("level_deg").get<double>(), options.linkage.servo_level_deg, 0.5);
  EXPECT_TRUE(std::filesystem::exists(state / "commissioning" / "calibration.before.json"));
  // The beam is level: the rig's daemon levelled it, at the rig's level, when it stopped.
  EXPECT_NEAR(board->servo_deg(), options.linkage.servo_level_deg, 0.5);

  // What the rig's daemon is to run from now on, with the figures.
  const json commissioned = json::parse(std::ifstream(state / "commissioning" / "serve.json"));
  const std::string preset = commissioned.at("preset").get<std::string>();
  EXPECT_TRUE(preset == "paper" || preset == "fine") << preset;
  EXPECT_EQ(commissioned.at("seed"), 3);
  EXPECT_TRUE(commissioned.at("profile").contains("plant.viscous_friction_per_s"));
  EXPECT_GE(commissioned.at("held_fraction").get<double>(), 0.9);
  ASSERT_EQ(commissioned.at("verification").size(), 2U);
  for (const auto& knock : commissioned.at("verification")) {
    EXPECT_LT(knock.at("settle_s").get<double>(), 60.0);
  }
  std::cout << "commissioned (" << test::board_name(kind) << ") in " << took_s
            << " s: " << commissioned.dump() << "\n";
  for (const char* file : {"q.json", "network.json", "identification/profile.json"}) {
    EXPECT_TRUE(std::filesystem::exists(state / file)) << file;
  }

  // The rig's daemon as a person starts it: the commissioned preset and model, and, once the
  // link is up, the learned controller resumed (the gate on the rig's model passes it again).
  board->link_at(port);
  test::DaemonProcess daemon;
  daemon.start({"serve", "--plant", "firmata", "--serial", port.string(), "--state-dir",
                state.string(), "--http", "127.0.0.1:0"},
               dir_ / "serve.log");
  ASSERT_TRUE(daemon.wait_for_port(20s)) << daemon.log();
  const std::string mode = commissioned.at("mode").get<std::string>();
  const std::string resumed = "entering " + mode;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (daemon.log().find(resumed) == std::string::npos &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(100ms);
  }
  const std::string log = daemon.log();
  EXPECT_NE(log.find("serving preset " + preset + " on the rig"), std::string::npos) << log;
  EXPECT_NE(log.find("the commissioned rig's preset and plant model"), std::string::npos) << log;
  EXPECT_NE(log.find(resumed), std::string::npos) << log;
  EXPECT_EQ(daemon.stop(10s), 0) << daemon.log();
}

TEST_F(CommissionOnBoard, OnTheFakeUnoALightRigEndsHeldAndItsDaemonUsesWhatWasLearned) {
  commission_and_serve(test::BoardKind::fake);
}

// The emulated Uno's suite name starts with Uno: tests/emulated_uno_tests.cmake labels it.
using UnoCommission = CommissionOnBoard;

TEST_F(UnoCommission, AStickyRigWithABenchsFlawsEndsHeldAndItsDaemonUsesWhatWasLearned) {
  commission_and_serve(test::BoardKind::uno);
}

using Commission = test::TempDirTest;

TEST_F(Commission, ABallHeldAtTheEndStopEndsStepOneWithTheBeamLevelAndNothingCommissioned) {
  test::BoardOptions options;
  options.ball_start_m = 0.4;
  auto board = test::make_board(test::BoardKind::fake, options);
  board->hold_ball(0.4);  // a hand, or a ball stuck at the stop
  const auto port = dir_ / "arduino";
  board->link_at(port);
  const auto state = dir_ / "state";
  const test::Outcome run = test::run_qbeamd(
      dir_, "commission --serial " + port.string() + " --state-dir " + state.string());
  EXPECT_EQ(run.status, 1) << run.out << run.err;
  EXPECT_NE(run.err.find("commission: step 1 (identify) failed: identify: the LQR did not bring "
                         "the ball to rest within 1 cm of the middle in 30 s"),
            std::string::npos)
      << run.err;
  EXPECT_NE(run.err.find("the beam is level"), std::string::npos) << run.err;
  EXPECT_NEAR(board->servo_deg(), 90.0, 0.5);
  EXPECT_FALSE(std::filesystem::exists(state / "commissioning" / "serve.json"));
  EXPECT_FALSE(std::filesystem::exists(state / "identification" / "profile.json"));
}

TEST_F(Commission, AStepOneThatFailsAfterCorrectingTheCalibrationSaysSoAndHowToUndoIt) {
  // A 2:1 linkage calibrated 1:1: the first record corrects calibration.json and is taken again;
  // a hand then holds the ball at the end stop, so the second record cannot start.
  test::BoardOptions options;
  options.ball_start_m = 0.4;
  options.linkage = test::Linkage{2.0, 91.0};
  ASSERT_FALSE(experiment_params().apply(options.config, kLightRig)) << "the rig's keys";
  auto board = test::make_board(test::BoardKind::fake, options);
  const auto port = dir_ / "arduino";
  board->link_at(port);
  const auto state = dir_ / "state";
  const auto kept = state / "commissioning" / "calibration.before.json";
  test::Outcome run;
  std::thread commission([&] {
    run = test::run_qbeamd(dir_, "commission --serial " + port.string() + " --state-dir " +
                                     state.string() + " --seed 3");
  });
  // A first record refused for uneven periods (a host stall) is taken again, up to three.
  const auto deadline = std::chrono::steady_clock::now() + 250s;
  while (!std::filesystem::exists(kept) && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(20ms);
  }
  board->hold_ball(0.4);
  commission.join();
  ASSERT_TRUE(std::filesystem::exists(kept)) << run.out << run.err;
  EXPECT_EQ(run.status, 1) << run.out << run.err;
  EXPECT_NE(run.out.find("the record again with the corrected one"), std::string::npos) << run.out;
  EXPECT_NE(run.err.find("commission: step 1 (identify) failed: identify: the LQR did not bring "
                         "the ball to rest"),
            std::string::npos)
      << run.err;
  EXPECT_NE(run.err.find("; the beam is level, " + (state / "calibration.json").string() +
                         " holds the linkage the rig showed (the one before is " + kept.string() +
                         ": copy it back to undo), and the earlier commissioning, if any, is "
                         "otherwise unchanged"),
            std::string::npos)
      << run.err;
  // What it says is so: the corrected ratio is saved, the 1:1 one kept.
  const json corrected = json::parse(std::ifstream(state / "calibration.json")).at("servo");
  EXPECT_NEAR(corrected.at("deg_per_beam_deg").get<double>(), 2.0, 0.6);
  EXPECT_EQ(json::parse(std::ifstream(kept)).at("servo").at("deg_per_beam_deg"), 1.0);
  EXPECT_NEAR(board->servo_deg(), 91.0, 0.5);
  EXPECT_FALSE(std::filesystem::exists(state / "commissioning" / "serve.json"));
}

TEST_F(Commission, BadOptionsAreNamedBeforeTheRigIsTouched) {
  const auto refused = [&](const std::string& args) {
    const test::Outcome run = test::run_qbeamd(dir_, "commission " + args);
    EXPECT_EQ(run.status, 2) << args;
    return run.err;
  };
  EXPECT_NE(refused("").find("--serial is required"), std::string::npos);
  EXPECT_NE(refused("--serial /nonexistent --hold-s 1").find("--hold-s: 1 is outside [5, 3600] s"),
            std::string::npos);
  EXPECT_NE(refused("--serial /nonexistent --duration-s 5").find("--duration-s: 5 is outside"),
            std::string::npos);
  EXPECT_NE(refused("--serial /nonexistent --preset nope").find("--preset: 'nope' is not a preset"),
            std::string::npos);
}

/// A port nobody listens on now: the rig's daemon is served on it, and on it again after a
/// commissioning, as a dashboard's daemon is on 8080.
int free_port() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof address;
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  auto* any = reinterpret_cast<sockaddr*>(&address);
  EXPECT_EQ(bind(fd, any, sizeof address), 0);
  EXPECT_EQ(getsockname(fd, any, &length), 0);
  close(fd);
  return ntohs(address.sin_port);
}

/// The dashboard's action: POST /api/v1/commissioning to the rig's daemon, which hands the rig
/// over to `qbeamd commission` and serves it again afterwards, on the same port.
class CommissionFromTheApi : public test::ApiTest {
 protected:
  /// POST /commissioning to the rig's daemon on a board of `kind` behind the light rig, through
  /// to the daemon served again driving with what was verified.
  void commission_through_the_api(test::BoardKind kind);
  /// The rig's daemon on the fake board, idle, as a person starts it before commissioning.
  void serve_on(test::Board& board) {
    board.link_at(dir_ / "arduino");
    port_ = free_port();
    daemon_.start({"serve", "--plant", "firmata", "--serial", (dir_ / "arduino").string(),
                   "--state-dir", state().string(), "--http", "127.0.0.1:" + std::to_string(port_),
                   "--set", "serve.start_mode=idle"},
                  dir_ / "stderr");
    ASSERT_TRUE(daemon_.wait_for_port(20s)) << daemon_.log();
    wait_ready();
  }
  void wait_ready() {
    (void)served_status([](const json& s) { return s.value("plant_ready", false); }, 30s);
  }
  /// GET /status until `done(it)`, through a restart of the daemon.
  json served_status(const std::function<bool(const json&)>& done, std::chrono::seconds timeout) {
    return poll("/api/v1/status", done, timeout);
  }
  [[nodiscard]] std::filesystem::path state() const { return dir_ / "state"; }

  /// GET /commissioning until `done(it)`, through the daemon's restart after it ends.
  json wait_commissioning(const std::function<bool(const json&)>& done,
                          std::chrono::seconds timeout) {
    return poll("/api/v1/commissioning", done, timeout);
  }
  /// GET `path` until `done(answer)`; a refused connection is the daemon's restart, waited out.
  json poll(const std::string& path, const std::function<bool(const json&)>& done,
            std::chrono::seconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    json seen;
    while (std::chrono::steady_clock::now() < deadline) {
      if (auto res = client().Get(path); res && res->status == 200) {
        seen = json::parse(res->body);
        if (done(seen)) {
          return seen;
        }
      }
      std::this_thread::sleep_for(100ms);
    }
    ADD_FAILURE() << path << " never reached the condition: " << seen.dump(2);
    return seen;
  }
  static bool has_line(const json& c, const std::string& text) {
    for (const auto& line : c.at("lines")) {
      if (line.get<std::string>().find(text) != std::string::npos) {
        return true;
      }
    }
    return false;
  }
  /// The daemon's log until it holds `text` (its restart after a commissioning says so).
  bool log_says(const std::string& text, std::chrono::seconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (daemon_.log().find(text) == std::string::npos) {
      if (std::chrono::steady_clock::now() > deadline) {
        return false;
      }
      std::this_thread::sleep_for(100ms);
    }
    return true;
  }
};

void CommissionFromTheApi::commission_through_the_api(test::BoardKind kind) {
  test::BoardOptions options;
  options.ball_start_m = 0.4;
  ASSERT_FALSE(experiment_params().apply(options.config, kLightRig)) << "the rig's keys";
  auto board = test::make_board(kind, options);
  serve_on(*board);
  const auto started = std::chrono::steady_clock::now();
  auto res = send("POST", "/api/v1/commissioning", json{{"seed", 3}, {"hold_s", 15}});
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  EXPECT_EQ(json::parse(res->body).at("state"), "starting");
  // Handed over: the loop does not run, and writes other than the e-stop are refused.
  (void)wait_commissioning(
      [](const json& c) { return c.at("state") == "running" && c.at("step") == 1; }, 30s);
  EXPECT_FALSE(get_json("/api/v1/status").at("plant_ready").get<bool>());
  EXPECT_EQ(get_json("/api/v1/status").at("commissioning").at("state"), "running");
  res = send("PUT", "/api/v1/mode", json{{"mode", "lqr"}});
  EXPECT_EQ(error_code(res), "commissioning");
  res = send("POST", "/api/v1/commissioning", json::object());
  EXPECT_EQ(error_code(res), "commissioning");

  const json ended = wait_commissioning(
      [](const json& c) {
        const auto state = c.at("state").get<std::string>();
        return state == "completed" || state == "failed" || state == "stopped";
      },
      840s);
  ASSERT_EQ(ended.at("state"), "completed") << ended.dump(2);
  EXPECT_EQ(ended.at("exit_status"), 0);
  EXPECT_EQ(ended.at("step"), 4);
  for (const char* said : {"step 1 of 4, identify", "passed the gate on the profile",
                           "step 3 of 4, deploy", "in the goal state after", "commissioned in"}) {
    EXPECT_TRUE(has_line(ended, said)) << said << "\n" << ended.dump(2);
  }
  const json commissioned = json::parse(std::ifstream(state() / "commissioning" / "serve.json"));
  const std::string mode = commissioned.at("mode").get<std::string>();
  // Served again on the same port: the commissioned preset and model, driving with what was
  // verified once the link is up.
  ASSERT_TRUE(log_says("serving again on the commissioned rig", 30s)) << daemon_.log();
  ASSERT_TRUE(log_says("commissioned: entering " + mode, 60s)) << daemon_.log();
  EXPECT_NE(daemon_.log().find("the commissioned rig's preset and plant model"), std::string::npos);
  const json status = served_status(
      [&](const json& s) { return s.at("mode") == mode && s.value("plant_ready", false); }, 30s);
  EXPECT_EQ(status.at("commissioning").at("state"), "completed");
  std::cout << "commissioned through the API (" << test::board_name(kind) << ") in "
            << std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count()
            << " s: " << commissioned.dump() << "\n";
  // What GET /commissioning shows outlives the restart: commissioning/last.json.
  EXPECT_TRUE(std::filesystem::exists(state() / "commissioning" / "last.json"));
  EXPECT_EQ(daemon_.stop(10s), 0) << daemon_.log();
  EXPECT_NEAR(board->servo_deg(), 90.0, 0.5);
}

TEST_F(CommissionFromTheApi, TheLightRigIsCommissionedAndServedAgainWithTheVerifiedController) {
  commission_through_the_api(test::BoardKind::fake);
}

// The emulated Uno's (tests/emulated_uno_tests.cmake labels the suite): the dashboard's request on
// the real StandardFirmata.
using UnoCommissionFromTheApi = CommissionFromTheApi;

TEST_F(UnoCommissionFromTheApi, TheLightRigIsCommissionedAndServedAgainWithTheVerifiedController) {
  commission_through_the_api(test::BoardKind::uno);
}

TEST_F(CommissionFromTheApi, AStopAndTheEStopEachEndItWithTheBeamLevelAndTheRigServedIdle) {
  test::BoardOptions options;
  options.ball_start_m = 0.4;
  auto board = test::make_board(test::BoardKind::fake, options);
  serve_on(*board);
  const auto stop_in_step_one = [&](const json& body, const std::string& path,
                                    const std::string& by) {
    auto res = send("POST", "/api/v1/commissioning", body);
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 202) << res->body;
    // The excitation has the beam: the LQR carrying the ball from the end stop to the middle.
    (void)wait_commissioning([](const json& c) { return has_line(c, "excitation:"); }, 60s);
    std::this_thread::sleep_for(500ms);
    res = send("POST", path, json(nullptr));
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200) << res->body;
    const json stopped =
        wait_commissioning([](const json& c) { return c.at("state") != "running"; }, 40s);
    EXPECT_EQ(stopped.at("state"), "stopped") << stopped.dump(2);
    EXPECT_EQ(stopped.at("stopped_by"), by);
    EXPECT_EQ(stopped.at("step"), 1);
    EXPECT_NEAR(board->servo_deg(), 90.0, 0.5) << "the beam is level";
    // Served again, idle, on the same port, the rig's link up.
    wait_ready();
    const json status = get_json("/api/v1/status");
    EXPECT_EQ(status.at("mode"), "idle");
    EXPECT_EQ(status.at("commissioning").at("state"), "stopped");
  };
  // A learning session under way: refused unless the request ends it (the dashboard's does).
  auto res = send("POST", "/api/v1/trials", json{{"trials", 3}});
  ASSERT_TRUE(res);
  ASSERT_LT(res->status, 300) << res->body;
  res = send("POST", "/api/v1/commissioning", json{{"hold_s", 5}});
  EXPECT_EQ(error_code(res), "learning");
  EXPECT_NE(json::parse(res->body).at("error").at("message").get<std::string>().find(
                "\"stop_learning\": true"),
            std::string::npos)
      << res->body;
  stop_in_step_one(json{{"hold_s", 5}, {"stop_learning", true}}, "/api/v1/commissioning/stop",
                   "POST /api/v1/commissioning/stop");
  EXPECT_TRUE(log_says("serving again, idle: the rig was not commissioned", 10s));
  stop_in_step_one(json{{"hold_s", 5}}, "/api/v1/estop", "the e-stop");
  EXPECT_FALSE(std::filesystem::exists(state() / "commissioning" / "serve.json"));
  EXPECT_FALSE(std::filesystem::exists(state() / "identification" / "profile.json"));
  res = send("POST", "/api/v1/commissioning/stop", json(nullptr));
  EXPECT_EQ(error_code(res), "not_commissioning");
}

TEST_F(CommissionFromTheApi, OnTheSimulatedPlantItIsRefusedAndABadBodyIsNamed) {
  start();
  EXPECT_EQ(get_json("/api/v1/commissioning").at("state"), "none");
  auto res = send("POST", "/api/v1/commissioning", json::object());
  EXPECT_EQ(error_code(res), "not_a_rig");
  EXPECT_EQ(res->status, 409);
  res = send("POST", "/api/v1/commissioning", json{{"hold_s", 1}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("hold_s"), std::string::npos) << res->body;
  res = send("POST", "/api/v1/commissioning", json{{"preset", "nope"}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("preset"), std::string::npos) << res->body;
  res = send("POST", "/api/v1/commissioning", json{{"holds", 60}});
  EXPECT_EQ(res->status, 400);
  EXPECT_NE(res->body.find("holds"), std::string::npos) << res->body;
  res = send("POST", "/api/v1/commissioning/stop", json(nullptr));
  EXPECT_EQ(error_code(res), "not_commissioning");
  EXPECT_EQ(get_json("/api/v1/status").at("commissioning").at("state"), "none");
}

}  // namespace
}  // namespace qbeam
