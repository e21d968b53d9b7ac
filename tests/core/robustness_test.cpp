#include "qbeam/core/robustness.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/network_controller.hpp"
#include "support/robustness_grid.hpp"

namespace qbeam {
namespace {

// The fine preset's seed 1, learned once for every test here.
const ExperimentResult& fine_seed_1() {
  static const ExperimentResult result = [] {
    ExperimentConfig config;
    EXPECT_FALSE(apply_preset(config, "fine"));
    config.run.seed = 1;
    return run_experiment(config);
  }();
  return result;
}

int grid_index(const RobustnessPoint& wanted) {
  const auto grid = robustness_grid();
  const auto it = std::find_if(grid.begin(), grid.end(), [&](const RobustnessPoint& p) {
    return std::abs(p.viscous_per_s - wanted.viscous_per_s) < 1e-9 &&
           std::abs(p.rolling_m_s2 - wanted.rolling_m_s2) < 1e-9 &&
           std::abs(p.servo_time_constant_s - wanted.servo_time_constant_s) < 1e-9 &&
           std::abs(p.period_s - wanted.period_s) < 1e-9;
  });
  EXPECT_NE(it, grid.end());
  return static_cast<int>(it - grid.begin());
}

ControllerEvaluation run_on(const ExperimentResult& learned, const RobustnessPoint& point,
                            Controller& controller) {
  const ExperimentConfig config = robustness_config(learned.config, point);
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  return evaluate_controller(config, space, controller, "network", config.eval.start_m);
}

// Two rigs where the network learned on the nominal plant misses, though it reads the nominal
// model's observer: at the paper's period a nearly undamped rail (c 0.2 1/s, rolling friction
// 10 cm/s²), where it never settles in 38 s, and at 20 ms the heaviest rolling friction with the
// slowest servo, where it takes 35 s into ±1 cm. Refined on each rig's model at its period, on
// that model's observer, it meets the target on both (3.5 s of 8 and 1.5 s of 3).
TEST(Robustness, TheNetworkRefinedOnARigsModelHoldsWhereTheNominalOneMisses) {
  const ExperimentResult& learned = fine_seed_1();
  ASSERT_GT(learned.refine.generations, 0);
  for (const RobustnessPoint point :
       {RobustnessPoint{0.2, 0.10, 0.05, 0.3192}, RobustnessPoint{10.0, 0.40, 0.1, 0.02}}) {
    SCOPED_TRACE("c " + std::to_string(point.viscous_per_s) + " period " +
                 std::to_string(point.period_s));
    NetworkController nominal = nominal_network_on_rig(learned, point);
    EXPECT_FALSE(meets_robustness_target(run_on(learned, point, nominal), point.period_s));
    NetworkController on_rig = network_refined_on_rig(learned, point, grid_index(point));
    EXPECT_EQ(on_rig.network().inputs(), 3);  // the observer's beam angle too
    const ControllerEvaluation e = run_on(learned, point, on_rig);
    EXPECT_TRUE(meets_robustness_target(e, point.period_s))
        << "settled " << e.tight_band.settled << " in " << e.tight_band.settling_time_s
        << " s, end stop " << e.reached_end_stop;
    EXPECT_LT(e.tight_band.settling_time_s, robustness_limit_s(point.period_s));
  }
}

// On the observer the network reads the model's estimate, not the observation's velocity, and
// reset() forgets it: the same readings give the same commands again.
// Any network of (position, velocity) will do, so no session is learned for it.
TEST(Robustness, TheObservedNetworkIgnoresTheReadingsVelocityAndResetForgetsTheEstimate) {
  ExperimentConfig c;
  ASSERT_FALSE(apply_preset(c, "fine"));
  Mlp net(2, 10);
  net.set_input_range(0, 0.0, c.plant.beam_length_m);
  net.set_input_range(1, -c.learn.velocity_limit_m_s, c.learn.velocity_limit_m_s);
  net.set_output_range(-c.learn.action_limit_rad, c.learn.action_limit_rad);
  Rng rng(5);
  net.initialise(rng);
  NetworkController observed(net, c.learn.action_limit_rad, c.plant, c.sensor, c.learn.period_s);
  NetworkController readings(net, c.learn.action_limit_rad);
  auto drive = [&](Controller& controller, double velocity_m_s) {
    controller.reset();
    std::vector<double> commands;
    for (int i = 0; i < 20; ++i) {
      Observation obs;
      obs.time_s = i * c.learn.period_s;
      obs.position_m = 0.15;
      obs.velocity_m_s = velocity_m_s;
      commands.push_back(controller.update(obs, c.learn.period_s));
    }
    return commands;
  };
  const auto at_rest = drive(observed, 0.0);
  EXPECT_EQ(drive(observed, 0.5), at_rest);  // the reading's velocity is not an input
  EXPECT_EQ(drive(observed, 0.0), at_rest);  // reset() started the estimate again
  EXPECT_NE(drive(readings, 0.5), drive(readings, 0.0));
}

}  // namespace
}  // namespace qbeam
