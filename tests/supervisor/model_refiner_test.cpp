// The model refiner rebuilds (s, a, R, s') only from consecutive periods of one trial, and value
// iteration on them changes Q where the samples say so.
#include "supervisor/model_refiner.hpp"

#include <gtest/gtest.h>

#include "qbeam/core/experiment_config.hpp"

namespace qbeam::daemon {
namespace {

TelemetrySample sample(std::uint64_t sequence, int trial, int iteration, double x_m,
                       double angle_rad) {
  TelemetrySample s;
  s.sequence = sequence;
  s.mode = Mode::kLearn;
  s.trial = trial;
  s.iteration = iteration;
  s.position_m = x_m;
  s.angle_rad = angle_rad;
  return s;
}

TEST(ModelRefiner, OnlyConsecutivePeriodsOfOneTrialAreTransitions) {
  ExperimentConfig config;
  config.learn.model = ModelUse::kRefine;
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  ModelRefiner refiner(space, config.learn);
  ASSERT_TRUE(refiner.enabled());
  const double a0 = space.action_rad(0);
  refiner.record(sample(1, 0, 1, 0.05, a0));
  refiner.record(sample(2, 0, 2, 0.10, a0));      // follows: 1
  refiner.record(sample(4, 0, 3, 0.15, a0));      // a sequence gap (a dropped sample): not
  refiner.record(sample(5, 1, 1, 0.20, a0));      // another trial: not
  refiner.record(sample(6, 1, 2, 0.25, 0.0123));  // follows: 2 (the action is sample 5's)
  refiner.record(sample(7, 1, 3, 0.30, a0));      // sample 6's angle is no action: not
  EXPECT_EQ(refiner.samples(), 2U);
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(space.states(), space.actions());
  Eigen::MatrixXi visits = Eigen::MatrixXi::Zero(space.states(), space.actions());
  EXPECT_GE(refiner.refine(q, visits), 1);
  EXPECT_EQ(visits.sum(), 2);
  EXPECT_LT(q.minCoeff(), 0.0);  // the paper's reward is never positive
}

TEST(ModelRefiner, OffRecordsNothing) {
  ExperimentConfig config;
  config.learn.model = ModelUse::kOff;
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  ModelRefiner refiner(space, config.learn);
  refiner.record(sample(1, 0, 1, 0.05, space.action_rad(0)));
  refiner.record(sample(2, 0, 2, 0.10, space.action_rad(0)));
  EXPECT_FALSE(refiner.enabled());
  EXPECT_EQ(refiner.samples(), 0U);
}

}  // namespace
}  // namespace qbeam::daemon
