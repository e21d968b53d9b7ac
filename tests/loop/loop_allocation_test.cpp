// Zero heap allocations in the loop's steady state, in every mode: every operator new in this
// binary is counted while the loop steps.
#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <thread>

#include "loop/control_loop.hpp"
#include "plant/firmata/firmata_plant.hpp"
#include "qbeam/core/experiment.hpp"
#include "support/count_allocations.hpp"
#include "support/fake_arduino.hpp"
#include "support/temp_dir.hpp"
#include "support/test_loop.hpp"

namespace qbeam::daemon {
namespace {

using test::TestLoop;

cmd::SetMode mode(Mode m) { return cmd::SetMode{m}; }

struct Counts {
  long allocations;
  long frees;
};

Counts count_steps(TestLoop& loop, int periods) {
  const test::CountAllocations counter;
  for (int i = 0; i < periods; ++i) {
    loop.step();
    while (loop->pop_telemetry()) {
    }
    while (loop->pop_trial()) {
    }
  }
  return Counts{test::CountAllocations::allocations(), test::CountAllocations::frees()};
}

void install(TestLoop& loop) {
  install_learned(loop.handle());
  loop.step();
}

/// A preset, and "+events" for the plant's event integrator (the simulation's default is rk4).
class LoopAllocation : public ::testing::TestWithParam<const char*> {};

TEST_P(LoopAllocation, NoneInAnyModeOverThousandsOfPeriods) {
  ExperimentConfig config;
  const std::string param = GetParam();
  const auto plus = param.find('+');
  ASSERT_FALSE(apply_preset(config, param.substr(0, plus)));
  if (plus != std::string::npos) {
    ASSERT_EQ(param.substr(plus + 1), "events");
    config.plant.integrator = Integrator::kEvents;
  }
  config.net.refine_generations = 0;  // off the loop, and uncounted: seconds of simulation here
  // The fine preset's network mode runs the observer beside the network (net.inputs=observer).
  EXPECT_EQ(config.net.inputs == NetworkInputs::kObserver, param.starts_with("fine"));
  TestLoop loop(config, 7);
  // Learning: a whole session of trials, trial ends and Q publication included.
  ASSERT_NE(loop->post(cmd::StartLearning{5}), 0U);
  loop.step();
  const Counts learning = count_steps(loop, 3000);
  EXPECT_EQ(learning.allocations, 0);
  EXPECT_EQ(learning.frees, 0);
  EXPECT_GT(loop->status().q_updates, 1000U);
  install(loop);
  // Replacing Q (the model refinement's hand-back) copies in place.
  ASSERT_NE(loop->post(cmd::ReplaceQ{new Eigen::MatrixXd(Eigen::MatrixXd::Constant(  // NOLINT
                loop->space().states(), loop->space().actions(), -1.0))}),
            0U);
  const Counts replacing = count_steps(loop, 10);
  EXPECT_EQ(replacing.allocations, 0);
  EXPECT_EQ(replacing.frees, 0);
  EXPECT_EQ(loop->free_retired(), 1U);  // the replaced table
  // The API's commands: an uploaded Q with its counts, a reset, a setpoint, a seeded session
  // with its own limits, its stop, the emergency stop and its reset.
  const auto states = loop->space().states();
  const auto actions = loop->space().actions();
  const std::vector<CommandBody> commands{
      cmd::ReplaceQ{
          new Eigen::MatrixXd(Eigen::MatrixXd::Constant(states, actions, -2.0)),  // NOLINT
          new Eigen::MatrixXi(Eigen::MatrixXi::Constant(states, actions, 3))},    // NOLINT
      cmd::ResetQ{},
      cmd::SetSetpoint{0.25},
      cmd::StartLearning{2, 11, 50, 5},
      cmd::StopLearning{},
      cmd::Estop{},
      cmd::ResetFault{}};
  for (const CommandBody& c : commands) {
    ASSERT_NE(loop->post(OwnedCommand(c)), 0U);
    const Counts counts = count_steps(loop, 200);
    EXPECT_EQ(counts.allocations, 0) << c.index();
    EXPECT_EQ(counts.frees, 0) << c.index();
  }
  EXPECT_EQ(loop->status().max_iterations, 50);
  EXPECT_EQ(loop->status().mode, Mode::kIdle);
  loop->free_retired();
  // An identification from start to its end (the period changed twice), and one stopped.
  for (const int periods : {2000, 100}) {
    ExcitationParams excitation;
    excitation.duration_s = 20.0;                                         // 1000 periods of 0.02 s
    ASSERT_NE(loop->post(cmd::StartIdentification{new IdentificationRun(  // NOLINT: owned
                  excitation, config.plant, config.sensor)}),
              0U);
    loop.step();
    const Counts counts = count_steps(loop, periods);
    EXPECT_EQ(counts.allocations, 0) << "identify, " << periods << " periods";
    EXPECT_EQ(counts.frees, 0) << "identify, " << periods << " periods";
    if (periods < 1000) {
      EXPECT_EQ(loop->status().mode, Mode::kIdentify);
      ASSERT_NE(loop->post(cmd::StopIdentification{}), 0U);
      const Counts stop = count_steps(loop, 10);
      EXPECT_EQ(stop.allocations, 0);
      EXPECT_EQ(stop.frees, 0);
    }
    EXPECT_EQ(loop->status().mode, Mode::kIdle);
    EXPECT_EQ(loop->free_retired(), 1U);  // the run, handed back
  }
  loop->free_retired();
  install(loop);  // the reset dropped the tabular policy with Q
  for (const Mode m : {Mode::kIdle, Mode::kTabular, Mode::kNetwork, Mode::kPid, Mode::kLqr,
                       Mode::kManual, Mode::kSafe}) {
    ASSERT_NE(loop->post(mode(m)), 0U);
    loop.step();
    const Counts counts = count_steps(loop, 2000);
    EXPECT_EQ(counts.allocations, 0) << kModeNames[static_cast<std::size_t>(m)];
    EXPECT_EQ(counts.frees, 0) << kModeNames[static_cast<std::size_t>(m)];
    EXPECT_EQ(loop->status().mode, m);
  }
  // Mode agent on the real clock: an episode, an action most periods, misses, the fallback.
  ASSERT_NE(loop->post(cmd::ResetFault{}), 0U);  // the list ended in safe
  ASSERT_NE(loop->post(cmd::StartAgent{AgentClock::kRealTime, false, true, 100000, 50, Mode::kLqr}),
            0U);
  loop.step();
  ASSERT_EQ(loop->status().mode, Mode::kAgent);
  AgentChannel& channel = loop->agent();
  std::uint64_t sequence = channel.action.read().sequence;
  AgentAction reset;
  reset.sequence = ++sequence;
  reset.reset = true;
  reset.reset_start_m = 0.1;
  channel.action.write(reset);
  {
    const test::CountAllocations counter;
    for (int i = 0; i < 2000 && loop->status().mode == Mode::kAgent; ++i) {
      if (i % 7 != 0 && i < 1500) {
        AgentAction act;
        act.sequence = ++sequence;
        act.period = channel.observation.read().period;
        act.angle_rad = i > 1490 ? 0.0 : channel.observation.read().position_m < 0.2 ? 0.05 : -0.05;
        channel.action.write(act);
      }
      loop.step();
      while (loop->pop_telemetry()) {
      }
    }
    EXPECT_EQ(test::CountAllocations::allocations(), 0) << "agent";
    EXPECT_EQ(test::CountAllocations::frees(), 0) << "agent";
  }
  // 50 misses in a row after the 1500th period, the beam level meanwhile.
  EXPECT_EQ(loop->status().mode, Mode::kLqr);
  EXPECT_EQ(loop->status().agent_fallbacks, 1U);
}

INSTANTIATE_TEST_SUITE_P(Presets, LoopAllocation,
                         ::testing::Values("paper", "fine", "paper+events", "fine+events"));

/// Steps the loop every `period_s` of wall time, `periods` times, counting the loop thread's
/// allocations (the fake board and the link thread allocate by design).
Counts count_timed_steps(TestLoop& loop, int periods, double period_s) {
  const test::CountAllocations counter(true);
  for (int i = 0; i < periods; ++i) {
    loop.step();
    while (loop->pop_telemetry()) {
    }
    while (loop->pop_trial()) {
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
  // 200 ms without a report before no_sample (the default: 30 ms with reports every 10 ms), as in
  // firmata_plant_test.cpp: this test counts allocations on the paths it names, and a gap the
  // loaded machine makes would fault it off the PID path (a CI run ended in safe there).
  rig.sample_timeout_periods = 40;
  auto plant = std::make_unique<FirmataPlant>((dir_ / "arduino").string(), rig, config,
                                              default_calibration(0.40));
  FirmataPlant& firmata = *plant;
  firmata.start(79);  // as the daemon starts it: one below the loop's 80, where allowed
  TestLoop loop(config, std::move(plant));
  for (int i = 0; i < 1000 && !loop->status().plant_ready; ++i) {
    count_timed_steps(loop, 1, kPeriod);
  }
  ASSERT_TRUE(loop->status().plant_ready);
  // Learning, then PID: the decoder, the servo writes, the stuck and range checks.
  ASSERT_NE(loop->post(cmd::StartLearning{2, 0, 100}), 0U);
  Counts counts = count_timed_steps(loop, 300, kPeriod);
  EXPECT_EQ(counts.allocations, 0);
  EXPECT_EQ(counts.frees, 0);
  ASSERT_NE(loop->post(mode(Mode::kPid)), 0U);
  board.inject({0x01, 0xE0, 0x02, 0xF0, 0x79, 0x33});  // garbage: built here, before counting
  counts = count_timed_steps(loop, 200, kPeriod);
  EXPECT_EQ(counts.allocations, 0);
  EXPECT_EQ(counts.frees, 0);
  EXPECT_EQ(loop->status().mode, Mode::kPid) << firmata.describe().dump();
  EXPECT_GT(firmata.counters().decode_errors, 0U);
  // The cable pulled and plugged back in: the fault, the safe state, the new link's first reads.
  board.unplug();
  counts = count_timed_steps(loop, 20, kPeriod);
  EXPECT_EQ(loop->status().mode, Mode::kSafe);
  board.plug_in();
  board.link_at(dir_ / "arduino");
  for (int i = 0; i < 1000 && firmata.connects() < 2; ++i) {
    const Counts more = count_timed_steps(loop, 1, kPeriod);
    counts.allocations += more.allocations;
    counts.frees += more.frees;
  }
  ASSERT_EQ(firmata.connects(), 2U);
  ASSERT_NE(loop->post(cmd::ResetFault{}), 0U);
  const Counts after = count_timed_steps(loop, 100, kPeriod);
  EXPECT_EQ(counts.allocations + after.allocations, 0);
  EXPECT_EQ(counts.frees + after.frees, 0);
  EXPECT_EQ(loop->status().mode, Mode::kIdle);
}

TEST(PlacementAllocation, NoneThroughPlacingRetryingPausingAndWaiting) {
  const OnThread as_loop(rt::loop_thread);
  ExperimentConfig config;
  config.learn.placement_timeout_s = 1.0;
  config.learn.placement_attempts = 2;
  LqrController lqr = make_lqr(config);
  BallPlacement placement(config.learn, config.sensor.noise_m, config.learn.period_s, lqr);
  std::uint64_t period = 0;
  int placed = 0;
  const test::CountAllocations counter;
  for (int round = 0; round < 50; ++round) {
    placement.begin(0.10, round % 2 == 1, period);
    for (int k = 0; k < 20; ++k) {  // attempts time out at 0.3192 s periods, then pause
      placed += placement.update(Observation{0.0, 0.30, 0.0}, period++).placed ? 1 : 0;
    }
    (void)placement.continue_requested(period);
    for (int k = 0; k < 10; ++k) {  // at rest at the start: placed, and the trial would start
      if (placement.update(Observation{0.0, 0.10, 0.0}, period++).placed) {
        ++placed;
        break;
      }
    }
    placement.end();
  }
  EXPECT_EQ(test::CountAllocations::allocations(), 0);
  EXPECT_EQ(test::CountAllocations::frees(), 0);
  EXPECT_EQ(placed, 50);  // every round ended placed: the counted paths were all run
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
