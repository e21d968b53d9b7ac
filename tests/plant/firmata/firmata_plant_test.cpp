// The Firmata plant against a fake Uno on a pseudo-terminal: the same serial, protocol,
// calibration and fault code that real hardware runs. The test thread plays the loop, calling
// read() and write() once a period.
#include "plant/firmata/firmata_plant.hpp"

#include <gtest/gtest.h>
#include <sched.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>

#include "support/fake_arduino.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

using namespace std::chrono_literals;
constexpr double kPeriod_s = 0.01;

class FirmataPlantTest : public test::TempDirTest {
 protected:
  static ExperimentConfig config() {
    ExperimentConfig c;
    c.learn.period_s = kPeriod_s;
    return c;
  }
  static RigParams params() {
    RigParams p;
    p.banner_timeout_s = 1.0;
    p.reply_timeout_s = 0.5;
    p.reconnect_min_s = 0.05;
    p.reconnect_max_s = 0.2;
    p.stuck_s = 0.5;
    // 200 ms without a report before no_sample (the daemon's default is 3 periods): the fake
    // board is a thread of this test, and on a loaded machine a gap of 30 ms is no fault of the
    // link. No test here is about how soon a silent board is noticed, only that it is.
    p.sample_timeout_periods = 20;
    return p;
  }
  /// The API's status.plant. The test is the loop's thread and the API's by turns, never both at
  /// once, which the analysis cannot see.
  static nlohmann::json status_of(const FirmataPlant& plant) QBEAM_NO_THREAD_SAFETY_ANALYSIS {
    return plant.describe();
  }
  /// One period as the loop runs it.
  static Measurement period(FirmataPlant& plant, double angle_rad = 0.0)
      QBEAM_REQUIRES(rt::loop_thread) {
    const Measurement m = plant.read();
    plant.write(angle_rad);
    std::this_thread::sleep_for(std::chrono::duration<double>(kPeriod_s));
    return m;
  }
  /// Runs periods until `done` (true) or `timeout` (false).
  template <class Done>
  static bool run_until(FirmataPlant& plant, Done done, std::chrono::milliseconds timeout,
                        double angle_rad = 0.0) QBEAM_REQUIRES(rt::loop_thread) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      period(plant, angle_rad);
      if (done()) {
        return true;
      }
    }
    return false;
  }
  static bool ready_soon(FirmataPlant& plant) QBEAM_REQUIRES(rt::loop_thread) {
    return run_until(
        plant, [&]() QBEAM_REQUIRES(rt::loop_thread) { return plant.ready(); }, 5s);
  }
  [[nodiscard]] std::filesystem::path link() const { return dir_ / "arduino"; }

  struct Rig {
    test::FakeArduino& board;
    FirmataPlant& plant;
  };
  /// A fake Uno behind dir_/arduino and the plant on it, its link thread started.
  Rig connect(const test::FakeArduino::Options& options = {},
              const Calibration& calibration = default_calibration(0.40),
              const RigParams& rig = params()) {
    board_ = std::make_unique<test::FakeArduino>(options);
    board_->link_at(link());
    plant_ = std::make_unique<FirmataPlant>(link().string(), rig, config(), calibration);
    plant_->start(79);  // as the daemon starts it: one below the loop's 80, where allowed
    return {*board_, *plant_};
  }

  std::unique_ptr<test::FakeArduino> board_;
  std::unique_ptr<FirmataPlant> plant_;  ///< destroyed first: its link thread uses the board's port
};

TEST_F(FirmataPlantTest, HandshakesByBannerReadsTheRailAndWritesTheServoOnlyOnChange) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  const Rig rig = connect();
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant)) << status_of(plant).dump();
  const auto status = status_of(plant);
  EXPECT_EQ(status.at("backend"), "termios");  // libserialport 0.1.1 refuses ptys
  EXPECT_TRUE(status.contains("backend_reason"));
  EXPECT_EQ(status.at("board").at("firmware"), "StandardFirmata.ino");
  EXPECT_EQ(status.at("board").at("announced"), true);
  EXPECT_EQ(status.at("board").at("analog_pin"), 14);
  EXPECT_EQ(board.sampling_interval_ms(), 10);
  EXPECT_TRUE(board.reporting());
  EXPECT_EQ(board.version_queries(), 0);
  // The ball rests at 10 cm: the reading says so (10-bit over 40 cm: 0.04 cm a step).
  Measurement m{};
  for (int i = 0; i < 10; ++i) {
    m = period(plant);
  }
  EXPECT_NEAR(m.position_m, 0.10, 0.005);
  const int writes_before = board.servo_writes();
  for (int i = 0; i < 20; ++i) {
    period(plant, 0.05);  // the same command, period after period
  }
  std::this_thread::sleep_for(50ms);
  EXPECT_EQ(board.servo_writes(), writes_before + 1);
  EXPECT_NEAR(board.servo_deg(), 90.0 + 0.05 * 180.0 / 3.14159265358979323846, 0.1);
  EXPECT_EQ(plant.fault(), Fault::kNone);
  EXPECT_GT(plant.counters().samples, 5U);
}

/// read(2)-like calls the calling thread has made so far (/proc/thread-self/io's syscr).
std::uint64_t reads_by_this_thread() {
  std::ifstream io("/proc/thread-self/io");
  std::string key;
  std::uint64_t value = 0;
  while (io >> key >> value) {
    if (key == "syscr:") {
      return value;
    }
  }
  ADD_FAILURE() << "no syscr in /proc/thread-self/io";
  return 0;
}

/// The scheduling policy and priority of this process's thread named `name`; -1 if none.
std::pair<int, int> policy_of_thread(const std::string& name) {
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task")) {
    std::ifstream comm(task.path() / "comm");
    std::string line;
    if (std::getline(comm, line) && line == name) {
      const auto tid = static_cast<pid_t>(std::stol(task.path().filename().string()));
      sched_param sp{};
      sched_getparam(tid, &sp);
      return {sched_getscheduler(tid), sp.sched_priority};
    }
  }
  return {-1, -1};
}

TEST_F(FirmataPlantTest, TheLinkThreadRunsAtThePriorityAskedWhereAllowed) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  // The daemon asks for one below the loop's; without the privilege it is SCHED_OTHER.
  const Rig rig = connect();
  ASSERT_TRUE(ready_soon(rig.plant));
  sched_param probe{};
  probe.sched_priority = 1;
  const bool allowed = sched_setscheduler(0, SCHED_FIFO, &probe) == 0;
  if (allowed) {
    probe.sched_priority = 0;
    sched_setscheduler(0, SCHED_OTHER, &probe);
  }
  const auto [policy, priority] = policy_of_thread("qbeam-serial");
  if (allowed) {
    EXPECT_EQ(policy, SCHED_FIFO);
    EXPECT_EQ(priority, 79);
  } else {
    EXPECT_EQ(policy, SCHED_OTHER);
  }
}

TEST_F(FirmataPlantTest, TheLoopsSideNeverReadsThePort) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  // A read(2) of a tty that has nothing waits for the kernel's worker that hands received bytes
  // to the line discipline, at normal priority: a CI run's loop met 4 overruns so, on an
  // emulated Uno. The link thread reads; the loop's read() only takes what it brought.
  const Rig rig = connect();
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  const std::uint64_t first = reads_by_this_thread();
  const std::uint64_t cost = reads_by_this_thread() - first;  // what one look costs
  const std::uint64_t before = reads_by_this_thread();
  const std::uint64_t samples_before = plant.counters().samples;
  for (int i = 0; i < 30; ++i) {
    period(plant, i % 2 == 0 ? 0.05 : -0.05);
  }
  EXPECT_EQ(reads_by_this_thread() - before, cost);
  EXPECT_GT(plant.counters().samples, samples_before + 10);  // the reports still came
  EXPECT_EQ(plant.fault(), Fault::kNone);
}

TEST_F(FirmataPlantTest, QueriesABoardThatDoesNotAnnounceItself) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  test::FakeArduino::Options options;
  options.banner = false;
  const Rig rig = connect(options);
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant)) << status_of(plant).dump();
  EXPECT_EQ(status_of(plant).at("board").at("announced"), false);
  EXPECT_GE(board.version_queries(), 1);
}

TEST_F(FirmataPlantTest, ASilentBoardNeverComesUpAndSaysWhy) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  test::FakeArduino::Options options;
  options.banner = false;
  options.answer_queries = false;
  RigParams p = params();
  p.banner_timeout_s = 0.2;
  p.reply_timeout_s = 0.2;
  FirmataPlant& plant = connect(options, default_calibration(0.40), p).plant;
  EXPECT_FALSE(run_until(
      plant, [&]() QBEAM_REQUIRES(rt::loop_thread) { return plant.ready(); }, 1500ms));
  const auto status = status_of(plant);
  EXPECT_EQ(status.at("link"), "connecting");
  EXPECT_NE(status.at("last_error").get<std::string>().find("no Firmata version report"),
            std::string::npos)
      << status.dump();
  // A banner timeout shorter than an Uno's boot never lets it announce itself: said.
  EXPECT_NE(status.at("last_error").get<std::string>().find("after rig.banner_timeout_s (0.2 s)"),
            std::string::npos)
      << status.dump();
  EXPECT_GE(status.at("failed_attempts").get<int>(), 2);
  EXPECT_EQ(plant.fault(), Fault::kNone);  // never linked: nothing to latch
}

TEST_F(FirmataPlantTest, GarbageCostsOnlyTheBrokenMessages) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  const Rig rig = connect();
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  const auto before = plant.counters();
  board.inject({0x13, 0x37, 0xE0, 0x05});  // stray bytes, then a report cut short
  board.inject({0xF0, 0x71, 0x41, 0x00});  // a string sysex cut short by the next report
  board.inject({0xF0, 0x79});              // and a firmware report never finished
  board.inject({0x22, 0xF7});
  // A whole report whose value no 10-bit converter reads (a data byte corrupted on the line):
  // dropped, not taken for a ball at 16 m.
  board.inject({0xE0, 0x7F, 0x7F});
  for (int i = 0; i < 30; ++i) {
    period(plant);
  }
  const auto after = plant.counters();
  EXPECT_GE(after.decode_errors - before.decode_errors, 5U);
  EXPECT_GT(after.samples - before.samples, 20U);  // reports kept coming through
  EXPECT_EQ(plant.fault(), Fault::kNone);
  EXPECT_TRUE(plant.ready());
}

TEST_F(FirmataPlantTest, HangupFaultsAtOnceAndTheLinkComesBackWhenThePortReturns) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  const Rig rig = connect();
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  board.unplug();
  int periods = 0;
  while (plant.fault() == Fault::kNone && periods < 100) {
    period(plant);
    ++periods;
  }
  // The link thread sees the hang-up as it happens; the loop faults at its next read(), or a
  // few periods later when the machine is slow to run that thread.
  EXPECT_LE(periods, 5);
  EXPECT_EQ(plant.fault(), Fault::kHangup);
  EXPECT_FALSE(plant.ready());
  EXPECT_FALSE(plant.reset_fault());  // not while the link is down
  // Plugged in again (a new pty behind the same symlink, as udev does): reconnects by itself.
  board.plug_in();
  board.link_at(link());
  ASSERT_TRUE(run_until(
      plant, [&] { return plant.link_up(); }, 5s))
      << status_of(plant).dump();
  EXPECT_EQ(plant.connects(), 2U);
  EXPECT_EQ(plant.fault(), Fault::kHangup);  // latched until reset
  EXPECT_TRUE(plant.reset_fault());
  EXPECT_TRUE(ready_soon(plant));
}

TEST_F(FirmataPlantTest, ReportsThatStopFaultAsNoSampleAndReconnect) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  const Rig rig = connect();
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  board.pause_reports(true);
  ASSERT_TRUE(run_until(
      plant, [&]() QBEAM_REQUIRES(rt::loop_thread) { return plant.fault() != Fault::kNone; }, 1s));
  EXPECT_EQ(plant.fault(), Fault::kNoSample);
  board.pause_reports(false);
  ASSERT_TRUE(run_until(
      plant, [&] { return plant.link_up(); }, 5s));
  EXPECT_TRUE(plant.reset_fault());
}

TEST_F(FirmataPlantTest, AStuckSensorFaultsOnlyOnceTheBeamTiltedBothWays) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  const Rig rig = connect();
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  board.stick_at(400);
  // Level beam: a ball at rest reads the same; that is no fault.
  EXPECT_FALSE(run_until(
      plant, [&]() QBEAM_REQUIRES(rt::loop_thread) { return plant.fault() != Fault::kNone; }, 800ms,
      0.0));
  // Tilted one way, then the other: a real ball would have rolled.
  run_until(
      plant, [] { return false; }, 300ms, 0.1);
  EXPECT_TRUE(run_until(
      plant, [&]() QBEAM_REQUIRES(rt::loop_thread) { return plant.fault() != Fault::kNone; }, 1s,
      -0.1));
  EXPECT_EQ(plant.fault(), Fault::kStuckSensor);
  EXPECT_TRUE(plant.link_up());  // the link is fine; the beam is levelled by the loop
  board.stick_at(-1);
  EXPECT_TRUE(plant.reset_fault());
}

TEST_F(FirmataPlantTest, ReadingsOffTheCalibratedBeamFault) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  Calibration c = default_calibration(0.40);
  c.points[0] = {200.0, 0.0};
  c.points[1] = {900.0, 0.40};
  const Rig rig = connect({}, c);
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  EXPECT_EQ(plant.fault(), Fault::kNone);  // the ball at 10 cm reads 256 → 3.2 cm
  board.stick_at(20);                      // a broken wire reads near 0 → −10.3 cm
  ASSERT_TRUE(run_until(
      plant, [&]() QBEAM_REQUIRES(rt::loop_thread) { return plant.fault() != Fault::kNone; }, 1s));
  EXPECT_EQ(plant.fault(), Fault::kOutOfRange);
}

// A wiper that loses contact for a few ms reads 0 V, which is a position on the beam (0 cm) and
// no fault: the loop must not see the ball jump there. A reading that stays is taken.
TEST_F(FirmataPlantTest, AWiperThatLosesContactForAMomentIsNotTakenForTheBall) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  const Rig rig = connect();
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  const double before_m = period(plant).position_m;
  ASSERT_GT(before_m, 0.05);
  for (int dropout = 0; dropout < 3; ++dropout) {
    board.stick_at(0);  // A0 reads 0 for a period (10 ms; reports every 10 ms)
    EXPECT_NEAR(period(plant).position_m, before_m, 0.02) << "dropout " << dropout;
    board.stick_at(-1);
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(period(plant).position_m, before_m, 0.02) << "dropout " << dropout;
    }
  }
  EXPECT_GE(plant.counters().dropouts, 1U);
  EXPECT_EQ(plant.fault(), Fault::kNone);
  // Held at 0 V for longer than rig.dropout_hold_s (50 ms): the reading is where the ball is.
  board.stick_at(0);
  EXPECT_TRUE(run_until(
      plant, [&]() QBEAM_REQUIRES(rt::loop_thread) { return plant.read().position_m < 0.005; },
      1s));
  EXPECT_EQ(status_of(plant).at("dropouts").get<std::uint64_t>(), plant.counters().dropouts);
}

TEST_F(FirmataPlantTest, ANewCalibrationAppliesToTheNextReadAndMovesTheLevel) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  const Rig rig = connect();
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  Calibration c = default_calibration(0.40);
  c.servo_level_deg = 80.0;
  plant.set_calibration(c);
  for (int i = 0; i < 5; ++i) {
    period(plant, 0.0);
  }
  std::this_thread::sleep_for(50ms);
  EXPECT_NEAR(board.servo_deg(), 80.0, 0.1);
}

TEST_F(FirmataPlantTest, ABoardThatRebootsIsReconnected) {
  const OnThread as_loop(rt::loop_thread);  // the test plays the loop's thread
  const Rig rig = connect();
  test::FakeArduino& board = rig.board;
  FirmataPlant& plant = rig.plant;
  ASSERT_TRUE(ready_soon(plant));
  board.inject({0xF9, 2, 5});  // the banner again, mid-run: a brownout reset
  ASSERT_TRUE(run_until(
      plant, [&]() QBEAM_REQUIRES(rt::loop_thread) { return plant.fault() != Fault::kNone; }, 1s));
  EXPECT_EQ(plant.fault(), Fault::kBoardReset);
  ASSERT_TRUE(run_until(
      plant, [&] { return plant.connects() == 2 && plant.link_up(); }, 5s));
}

}  // namespace
}  // namespace qbeam::daemon
