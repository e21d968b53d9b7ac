// Zero heap allocations in the loop's steady state, in every mode: every operator new in this
// binary is counted while the loop steps.
#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "control_loop.hpp"
#include "qbeam/core/experiment.hpp"
#include "rig/firmata_plant.hpp"
#include "support/count_allocations.hpp"
#include "support/fake_arduino.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

Command mode(Mode m) {
  Command c;
  c.kind = Command::Kind::kSetMode;
  c.mode = m;
  return c;
}

struct Counts {
  long allocations;
  long frees;
};

Counts count_steps(ControlLoop& loop, int periods) {
  const test::CountAllocations counter;
  for (int i = 0; i < periods; ++i) {
    loop.step();
    while (loop.telemetry().try_pop()) {
    }
    while (loop.trial_summaries().try_pop()) {
    }
  }
  return Counts{test::CountAllocations::allocations(), test::CountAllocations::frees()};
}

void install(ControlLoop& loop) {
  Mlp fitted;
  install_learned(loop, fitted);
  loop.step();
}

class LoopAllocation : public ::testing::TestWithParam<const char*> {};

TEST_P(LoopAllocation, NoneInAnyModeOverThousandsOfPeriods) {
  ExperimentConfig config;
  ASSERT_FALSE(apply_preset(config, GetParam()));
  ControlLoop loop(config, std::make_unique<SimPlant>(config, 7));
  // Learning: a whole session of trials, trial ends and Q publication included.
  Command start;
  start.kind = Command::Kind::kStartLearning;
  start.count = 5;
  ASSERT_TRUE(loop.post(start));
  loop.step();
  const Counts learning = count_steps(loop, 3000);
  EXPECT_EQ(learning.allocations, 0);
  EXPECT_EQ(learning.frees, 0);
  EXPECT_GT(loop.status().q_updates, 1000U);
  install(loop);
  // Replacing Q (the model refinement's hand-back) copies in place.
  Command replace;
  replace.kind = Command::Kind::kReplaceQ;
  replace.q = new Eigen::MatrixXd(Eigen::MatrixXd::Constant(  // NOLINT: handed to the loop
      loop.space().states(), loop.space().actions(), -1.0));
  ASSERT_TRUE(loop.post(replace));
  const Counts replacing = count_steps(loop, 10);
  EXPECT_EQ(replacing.allocations, 0);
  EXPECT_EQ(replacing.frees, 0);
  while (auto r = loop.retired().try_pop()) {
    delete r->q;  // NOLINT(cppcoreguidelines-owning-memory)
  }
  // The API's commands: an uploaded Q with its counts, a reset, a setpoint, a seeded session
  // with its own limits, its stop, the emergency stop and its reset.
  Command upload;
  upload.kind = Command::Kind::kReplaceQ;
  upload.q = new Eigen::MatrixXd(Eigen::MatrixXd::Constant(  // NOLINT: handed to the loop
      loop.space().states(), loop.space().actions(), -2.0));
  upload.visits = new Eigen::MatrixXi(Eigen::MatrixXi::Constant(  // NOLINT: handed to the loop
      loop.space().states(), loop.space().actions(), 3));
  Command reset;
  reset.kind = Command::Kind::kResetQ;
  Command setpoint;
  setpoint.kind = Command::Kind::kSetSetpoint;
  setpoint.value = 0.25;
  Command seeded;
  seeded.kind = Command::Kind::kStartLearning;
  seeded.count = 2;
  seeded.seed = 11;
  seeded.max_iterations = 50;
  seeded.settle_iterations = 5;
  Command stop;
  stop.kind = Command::Kind::kStopLearning;
  Command estop;
  estop.kind = Command::Kind::kEstop;
  Command clear;
  clear.kind = Command::Kind::kResetFault;
  for (const Command& c : {upload, reset, setpoint, seeded, stop, estop, clear}) {
    ASSERT_TRUE(loop.post(c));
    const Counts counts = count_steps(loop, 200);
    EXPECT_EQ(counts.allocations, 0) << static_cast<int>(c.kind);
    EXPECT_EQ(counts.frees, 0) << static_cast<int>(c.kind);
  }
  EXPECT_EQ(loop.status().max_iterations, 50);
  EXPECT_EQ(loop.status().mode, Mode::kIdle);
  while (auto r = loop.retired().try_pop()) {
    delete r->q;       // NOLINT(cppcoreguidelines-owning-memory)
    delete r->visits;  // NOLINT(cppcoreguidelines-owning-memory)
  }
  for (const Mode m : {Mode::kIdle, Mode::kTabular, Mode::kNetwork, Mode::kPid, Mode::kLqr,
                       Mode::kManual, Mode::kSafe}) {
    ASSERT_TRUE(loop.post(mode(m)));
    loop.step();
    const Counts counts = count_steps(loop, 2000);
    EXPECT_EQ(counts.allocations, 0) << kModeNames[static_cast<std::size_t>(m)];
    EXPECT_EQ(counts.frees, 0) << kModeNames[static_cast<std::size_t>(m)];
    EXPECT_EQ(loop.status().mode, m);
  }
}

INSTANTIATE_TEST_SUITE_P(Presets, LoopAllocation, ::testing::Values("paper", "fine"));

/// Steps the loop every `period_s` of wall time, `periods` times, counting the loop thread's
/// allocations (the fake board and the link thread allocate by design).
Counts count_timed_steps(ControlLoop& loop, int periods, double period_s) {
  const test::CountAllocations counter(true);
  for (int i = 0; i < periods; ++i) {
    loop.step();
    while (loop.telemetry().try_pop()) {
    }
    while (loop.trial_summaries().try_pop()) {
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(period_s));
  }
  return Counts{test::CountAllocations::allocations(), test::CountAllocations::frees()};
}

class RigLoopAllocation : public test::TempDirTest {};

TEST_F(RigLoopAllocation, NoneOnTheSerialPathThroughGarbageAHangupAndAReconnect) {
  constexpr double kPeriod = 0.005;
  ExperimentConfig config;
  config.learn.period_s = kPeriod;
  test::FakeArduino board(test::FakeArduino::Options{});
  board.link_at(dir_ / "arduino");
  RigParams rig;
  rig.banner_timeout_s = 1.0;
  rig.reconnect_min_s = 0.05;
  rig.reconnect_max_s = 0.1;
  auto plant = std::make_unique<FirmataPlant>((dir_ / "arduino").string(), rig, config,
                                              default_calibration(0.40));
  FirmataPlant& firmata = *plant;
  firmata.start();
  ControlLoop loop(config, std::move(plant));
  for (int i = 0; i < 1000 && !loop.status().plant_ready; ++i) {
    count_timed_steps(loop, 1, kPeriod);
  }
  ASSERT_TRUE(loop.status().plant_ready);
  // Learning, then PID: the decoder, the servo writes, the stuck and range checks.
  Command start;
  start.kind = Command::Kind::kStartLearning;
  start.count = 2;
  start.max_iterations = 100;
  ASSERT_TRUE(loop.post(start));
  Counts counts = count_timed_steps(loop, 300, kPeriod);
  EXPECT_EQ(counts.allocations, 0);
  EXPECT_EQ(counts.frees, 0);
  ASSERT_TRUE(loop.post(mode(Mode::kPid)));
  board.inject({0x01, 0xE0, 0x02, 0xF0, 0x79, 0x33});  // garbage: built here, before counting
  counts = count_timed_steps(loop, 200, kPeriod);
  EXPECT_EQ(counts.allocations, 0);
  EXPECT_EQ(counts.frees, 0);
  EXPECT_EQ(loop.status().mode, Mode::kPid);
  EXPECT_GT(firmata.counters().decode_errors, 0U);
  // The cable pulled and plugged back in: the fault, the safe state, the new link's first reads.
  board.unplug();
  counts = count_timed_steps(loop, 20, kPeriod);
  EXPECT_EQ(loop.status().mode, Mode::kSafe);
  board.plug_in();
  board.link_at(dir_ / "arduino");
  for (int i = 0; i < 1000 && firmata.connects() < 2; ++i) {
    const Counts more = count_timed_steps(loop, 1, kPeriod);
    counts.allocations += more.allocations;
    counts.frees += more.frees;
  }
  ASSERT_EQ(firmata.connects(), 2U);
  Command clear;
  clear.kind = Command::Kind::kResetFault;
  ASSERT_TRUE(loop.post(clear));
  const Counts after = count_timed_steps(loop, 100, kPeriod);
  EXPECT_EQ(counts.allocations + after.allocations, 0);
  EXPECT_EQ(counts.frees + after.frees, 0);
  EXPECT_EQ(loop.status().mode, Mode::kIdle);
}

TEST(LoopAllocationCounter, SeesAnAllocation) {
  const test::CountAllocations counter;
  static int* volatile sink = nullptr;
  sink = new int(1);  // NOLINT(cppcoreguidelines-owning-memory)
  delete sink;        // NOLINT(cppcoreguidelines-owning-memory)
  EXPECT_EQ(test::CountAllocations::allocations(), 1);
  EXPECT_EQ(test::CountAllocations::frees(), 1);
}

TEST(LoopAllocationCounter, ThisThreadOnlyIgnoresOtherThreads) {
  const test::CountAllocations counter(true);
  std::thread([] {
    static int* volatile sink = nullptr;
    sink = new int(2);  // NOLINT(cppcoreguidelines-owning-memory)
    delete sink;        // NOLINT(cppcoreguidelines-owning-memory)
  }).join();
  const long before = test::CountAllocations::allocations();
  static int* volatile mine = nullptr;
  mine = new int(3);  // NOLINT(cppcoreguidelines-owning-memory)
  delete mine;        // NOLINT(cppcoreguidelines-owning-memory)
  EXPECT_EQ(test::CountAllocations::allocations(), before + 1);
}

}  // namespace
}  // namespace qbeam::daemon
