// qbeamd identify --serial: the excitation run through the serial path on a board with known
// parameters (the fake Uno, a pseudo-terminal with the plant model behind it), the model fitted
// to what it recorded, and the profile saved in the state directory.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "qbeam/core/experiment_config.hpp"
#include "support/board.hpp"
#include "support/fake_board_fit.hpp"
#include "support/qbeamd_command.hpp"
#include "support/temp_dir.hpp"

namespace qbeam {
namespace {

using nlohmann::json;

/// A rig unlike the defaults the fit starts from: lighter rolling friction, a slower servo.
const std::vector<std::string> kRig{
    "plant.viscous_friction_per_s=2",    "plant.coulomb_friction_cm_s2=6",
    "plant.breakaway_friction_cm_s2=18", "plant.servo_time_constant_s=0.07",
    "plant.servo_rate_limit_deg_s=200",  "sensor.noise_cm=0.1",
};

#if defined(QBEAM_ASAN) || defined(QBEAM_TSAN)
// The sanitized builds run the same path on a shorter record: the fit alone takes several times
// longer there, and only the release build's figures are asserted.
constexpr const char* kDuration = " --duration-s 20";
constexpr const char* kPeriods = "1000";
#else
constexpr const char* kDuration = "";  // the default, 60 s
constexpr const char* kPeriods = "3000";
#endif

using test::rows_by_key;

using IdentifyOnTheRig = test::TempDirTest;

TEST_F(IdentifyOnTheRig, TheFitRecoversTheBoardsParametersThroughTheSerialPath) {
  test::BoardOptions options;
  // Where calibration leaves it: at the 40 cm end stop. The LQR brings it to rest at the middle
  // before the record starts; a record begun at the stop took its contact for friction (viscous
  // 4.10 1/s against 1.5 on the emulated Uno, a level "0.93 deg off").
  options.ball_start_m = 0.4;
  ASSERT_FALSE(experiment_params().apply(options.config, kRig)) << "the rig's keys";
  const auto state = dir_ / "state";
  // The fit assumes even periods, and the command says when its record is not: a period started
  // over two periods late, or over 20 % did (this VM stalls for hundreds of ms at times: CI runs'
  // records had stalls of 357 and 640 ms). As a person at a rig would, a flagged record is taken
  // again, on a fresh board, up to three records, whether its fit was saved or refused (a
  // stalled record once fitted 0.545 cm rms on its last quarter, over the 0.5 the command takes);
  // the accuracy below is asserted on the last, flagged or not.
  constexpr std::string_view kLate = "; the fit assumes even periods";
  // The figures depend on the board's thread and the command's keeping time through the record:
  // a stall of a period (the record's 20 ms) that the command's own flag let pass can still move
  // them (the daemon's identification of the same board in a CI run: the lag 10.3 % low, the
  // linkage and the viscous friction low too). A missed figure is the test's failure only when
  // the machine did not stall.
  test::TimingJudge timing(0.02);
  decltype(test::make_board(test::BoardKind::fake, options)) board;
  test::Outcome run;
  for (int attempt = 1; attempt <= 3; ++attempt) {
    board = test::make_board(test::BoardKind::fake, options);
    const auto port = dir_ / ("arduino-" + std::to_string(attempt));
    board->link_at(port);
    run = test::run_qbeamd(dir_, "identify --serial " + port.string() + " --state-dir " +
                                     state.string() + " --seed 5" + kDuration);
    if (run.out.find(kLate) == std::string::npos) {
      break;
    }
    std::cout << "record " << attempt << " flagged late, taken again:\n" << run.out << run.err;
  }
  timing.expect(run.status == 0, run.status == 0
                                     ? "the fit saved"
                                     : "the fit saved; it was not:\n" + run.out + run.err);
  if (run.status != 0) {
    QBEAM_TIMING_VERDICT(timing);
    return;
  }
  EXPECT_NE(
      run.out.find(std::string("recorded ") + kPeriods + " periods from StandardFirmata.ino 2.5"),
      std::string::npos)
      << run.out;
  EXPECT_NE(run.out.find("reports every 2 ms"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("the ball rested at the middle after "), std::string::npos) << run.out;
  // The beam is levelled at the end.
  EXPECT_NEAR(board->servo_deg(), 90.0, 0.5);

  // Saved where serve and experiment take it from.
  const auto saved = state / "identification";
  ASSERT_TRUE(std::filesystem::exists(saved / "profile.json")) << run.out;
  for (const char* file : {"identification.json", "identification.csv", "identification.svg"}) {
    EXPECT_TRUE(std::filesystem::exists(saved / file)) << file;
  }
  const json doc = json::parse(std::ifstream(saved / "identification.json"));
  const auto rows = rows_by_key(doc);
#if defined(QBEAM_ASAN) || defined(QBEAM_TSAN)
  // The sanitized builds check the serial path's code; the fit's accuracy is asserted on the
  // release build, whose timing is the product's.
  for (const char* key : {"plant.servo_time_constant_s", "plant.viscous_friction_per_s"}) {
    EXPECT_TRUE(rows.at(key).at("excited").get<bool>()) << key;
  }
  QBEAM_TIMING_VERDICT(timing);
  GTEST_SKIP() << "the fit's accuracy is asserted on the release build";
#endif
  // Every parameter is fitted (excited), ...
  const std::map<std::string, double> truth{
      {"plant.viscous_friction_per_s", 2.0},    {"plant.coulomb_friction_cm_s2", 6.0},
      {"plant.breakaway_friction_cm_s2", 18.0}, {"plant.servo_time_constant_s", 0.07},
      {"plant.servo_rate_limit_deg_s", 200.0},  {"sensor.noise_cm", 0.1},
  };
  for (const auto& [key, value] : truth) {
    ASSERT_EQ(rows.count(key), 1U) << key;
    EXPECT_TRUE(rows.at(key).at("excited").get<bool>()) << key;
  }
  // ... and near the board's (a missed figure fails only when the machine did not stall).
  test::judge_fake_board_fit(timing, doc);
  std::cout << run.out;  // the fitted table, for the log
  // The board's beam is level at 90 degrees, as the default calibration says.
  timing.expect_within("level offset", rows.at("level_offset_deg").at("value").get<double>(), 0.0,
                       0.2);

  // The profile is the fitted values, in the keys' units.
  const json profile = json::parse(std::ifstream(saved / "profile.json"));
  for (const auto& [key, value] : truth) {
    EXPECT_NEAR(profile.at(key).get<double>(), rows.at(key).at("value").get<double>(), 1e-6) << key;
  }
  QBEAM_TIMING_VERDICT(timing);
}

TEST_F(IdentifyOnTheRig, ABoardThatNeverAnswersEndsWithTheReasonAndNothingSaved) {
  const test::Outcome run =
      test::run_qbeamd(dir_, "identify --serial " + (dir_ / "no-such-port").string() +
                                 " --state-dir " + (dir_ / "state").string() +
                                 " --duration-s 12 --set rig.banner_timeout_s=0 "
                                 "rig.reconnect_min_s=0.1 rig.reconnect_max_s=0.2");
  EXPECT_EQ(run.status, 1) << run.out << run.err;
  EXPECT_NE(run.err.find("did not come up"), std::string::npos) << run.err;
  EXPECT_NE(run.err.find("no-such-port"), std::string::npos) << run.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "state" / "identification"));
}

TEST_F(IdentifyOnTheRig, ARigAndARecordAtOnceAreRefusedNamingBoth) {
  const test::Outcome run =
      test::run_qbeamd(dir_, "identify --serial /dev/null --record " + (dir_ / "r.csv").string());
  EXPECT_EQ(run.status, 2) << run.out << run.err;
  EXPECT_NE(run.err.find("--serial and --record"), std::string::npos) << run.err;
}

}  // namespace
}  // namespace qbeam
