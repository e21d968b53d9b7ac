// Proves that what the control loop calls allocates nothing after construction: every
// operator new in this binary is counted while a test's steady-state loop runs.
#include <gtest/gtest.h>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/pid_controller.hpp"
#include "qbeam/core/policy.hpp"
#include "qbeam/core/simulated_rig.hpp"
#include "qbeam/core/trial_learner.hpp"
#include "support/count_allocations.hpp"

namespace qbeam {
namespace {

using test::CountAllocations;

constexpr int kPeriods = 5000;

/// One closed loop like the daemon's: measure, estimate, control, actuate.
long allocations_of(Controller& controller, const ExperimentConfig& config) {
  SimulatedRig rig(config.plant, config.sensor, 1);
  StateEstimator estimator(config.estimator);
  rig.place_ball(0.05);
  CountAllocations counter;
  for (int i = 0; i < kPeriods; ++i) {
    const Observation obs = estimator.update(rig.measure());
    rig.advance(0.01, controller.update(obs, 0.01));
  }
  return CountAllocations::allocations();
}

TEST(Allocation, TheCounterSeesAnAllocation) {
  CountAllocations counter;
  static int* volatile sink = nullptr;  // volatile: the new cannot be elided
  sink = new int(3);                    // NOLINT(cppcoreguidelines-owning-memory)
  delete sink;                          // NOLINT(cppcoreguidelines-owning-memory)
  EXPECT_EQ(CountAllocations::allocations(), 1);
}

TEST(Allocation, ControllersAndThePlantAllocateNothingPerPeriod) {
  ExperimentConfig config;
  ASSERT_FALSE(apply_preset(config, "fine"));
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  QAgent agent(space.states(), space.actions(), config.learn, 1);
  TabularController tabular(space, extract_policy(space, agent));
  Mlp net(2, 10);
  Rng rng(1);
  net.initialise(rng);
  net.set_input_range(0, 0.0, 0.4);
  net.set_input_range(1, -0.15, 0.15);
  net.set_output_range(-0.1, 0.1);
  NetworkController network(net, 0.1);
  // The fine preset's network reads the observer (net.inputs=observer), with a third input.
  NetworkController observed = make_network_controller(config, with_extra_input(net, -0.1, 0.1));
  PidController pid(config.pid, config.plant, config.sensor, 0.01, 0.2, 0.35);
  LqrController lqr(config.lqr, config.plant, config.sensor, 0.01, 0.2, 0.35);
  ConstantController manual(0.01);
  EXPECT_EQ(allocations_of(tabular, config), 0);
  EXPECT_EQ(allocations_of(network, config), 0);
  EXPECT_EQ(allocations_of(observed, config), 0);
  EXPECT_EQ(allocations_of(pid, config), 0);
  EXPECT_EQ(allocations_of(lqr, config), 0);
  EXPECT_EQ(allocations_of(manual, config), 0);
}

TEST(Allocation, LearningAllocatesNothingPerPeriodUnderEverySelectionRule) {
  for (const auto selection :
       {Selection::kGreedy, Selection::kEpsilonGreedy, Selection::kBoltzmann}) {
    ExperimentConfig config;
    ASSERT_FALSE(apply_preset(config, "fine"));
    config.learn.selection = selection;
    config.learn.tie_break = TieBreak::kRandom;
    const LearningSpace space(config.learn, config.plant.beam_length_m);
    QAgent agent(space.states(), space.actions(), config.learn, 1);
    TrialLearner learner(space, agent, config.learn);
    SimulatedRig rig(config.plant, config.sensor, 1);
    StateEstimator estimator(config.estimator);
    Rng starts(2);
    CountAllocations counter;
    for (int trial = 0; trial < 20; ++trial) {
      rig.place_ball(starts.uniform(0.0, 0.4));
      estimator.reset();
      learner.begin_trial(trial);
      for (int i = 0; i < 400 && learner.ended() == TrialEnd::kRunning; ++i) {
        rig.advance(config.learn.period_s, learner.step(estimator.update(rig.measure())));
      }
    }
    EXPECT_EQ(CountAllocations::allocations(), 0) << "selection " << static_cast<int>(selection);
    EXPECT_GT(agent.updates(), 1000);
  }
}

}  // namespace
}  // namespace qbeam
