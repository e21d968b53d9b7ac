#include "qbeam/core/trial_learner.hpp"

#include <gtest/gtest.h>

namespace qbeam {
namespace {

Observation at(double x_m) { return Observation{0.0, x_m, 0.0}; }

/// A learner on the paper's 40 cm beam with its space and agent, trial 0 begun.
struct Learning {
  explicit Learning(const LearningParams& params)
      : p(params),
        space(p, 0.4),
        agent(space.states(), space.actions(), p, 1),
        learner(space, agent, p) {
    learner.begin_trial(0);
  }
  LearningParams p;
  LearningSpace space;
  QAgent agent;
  TrialLearner learner;
};

TEST(TrialLearner, SettlesOnceTheBallStayedKPeriodsInTheGoalState) {
  LearningParams p;
  p.settle_iterations = 3;
  Learning l(p);
  auto& learner = l.learner;
  auto& agent = l.agent;
  learner.step(at(0.05));
  learner.step(at(0.19));
  learner.step(at(0.21));
  learner.step(at(0.20));
  EXPECT_EQ(learner.ended(), TrialEnd::kRunning);  // in [16, 24) cm for 2 periods
  learner.step(at(0.23));                          // ... for 3 periods
  EXPECT_EQ(learner.ended(), TrialEnd::kSettled);
  EXPECT_EQ(learner.iterations(), 4);
  EXPECT_EQ(agent.updates(), 4);
  EXPECT_EQ(learner.step(at(0.2)), 0.0);  // level once ended
}

TEST(TrialLearner, ATrialThatStartsInTheGoalStillMakesKUpdates) {
  LearningParams p;
  p.settle_iterations = 10;
  Learning l(p);
  for (int i = 0; i < 10; ++i) {
    l.learner.step(at(0.20));
    EXPECT_EQ(l.learner.ended(), TrialEnd::kRunning) << "observation " << i + 1;
  }
  l.learner.step(at(0.20));
  EXPECT_EQ(l.learner.ended(), TrialEnd::kSettled);
  EXPECT_EQ(l.agent.updates(), 10);
}

TEST(TrialLearner, LeavingTheGoalRestartsTheCount) {
  LearningParams p;
  p.settle_iterations = 2;
  Learning l(p);
  auto& learner = l.learner;
  learner.step(at(0.20));
  learner.step(at(0.22));
  learner.step(at(0.30));
  learner.step(at(0.20));
  learner.step(at(0.20));
  EXPECT_EQ(learner.ended(), TrialEnd::kRunning);
  learner.step(at(0.20));
  EXPECT_EQ(learner.ended(), TrialEnd::kSettled);
}

TEST(TrialLearner, EndsAtTheIterationLimit) {
  LearningParams p;
  p.max_iterations = 5;
  Learning l(p);
  auto& learner = l.learner;
  for (int i = 0; i < 6; ++i) {
    learner.step(at(0.02));
  }
  EXPECT_EQ(learner.ended(), TrialEnd::kMaxIterations);
  EXPECT_EQ(learner.iterations(), 5);
}

TEST(TrialLearner, UpdatesWithTheRewardOfTheStateTheActionWasTakenIn) {
  LearningParams p;
  Learning l(p);
  auto& learner = l.learner;
  auto& agent = l.agent;
  const double angle = learner.step(at(0.04));  // state 0, first action (−20°)
  EXPECT_DOUBLE_EQ(angle, -20.0 * kRadPerDeg);
  learner.step(at(0.12));  // s' = state 1, whose Q is still 0
  // Eq. (7) in state 0: R = −100·|20 − 4| = −1600; eq. (8): Q(0,0) = −1600 + 0.99·0.
  EXPECT_NEAR(agent.q()(0, 0), -1600.0, 1e-9);
  EXPECT_NEAR(learner.trial_return(), -1600.0, 1e-9);
}

TEST(TrialLearner, ExplorationDecaysPerTrialToItsFloor) {
  LearningParams p;
  p.selection = Selection::kEpsilonGreedy;
  p.epsilon_start = 0.5;
  p.epsilon_decay = 0.5;
  p.epsilon_end = 0.1;
  Learning l(p);
  auto& learner = l.learner;
  EXPECT_DOUBLE_EQ(learner.epsilon(), 0.5);
  learner.begin_trial(1);
  EXPECT_DOUBLE_EQ(learner.epsilon(), 0.25);
  learner.begin_trial(5);
  EXPECT_DOUBLE_EQ(learner.epsilon(), 0.1);
}

TEST(LearningSpace, RewardIsEquationSevenPlusThePenalties) {
  LearningParams p;
  p.angle_penalty_per_rad = 2.0 / kRadPerDeg;         // 2 per degree
  p.angle_change_penalty_per_rad = 1.0 / kRadPerDeg;  // 1 per degree
  const LearningSpace space(p, 0.4);
  const double r = space.reward(at(0.15), 5.0 * kRadPerDeg, 2.0 * kRadPerDeg);
  EXPECT_NEAR(r, -100.0 * 5.0 - 2.0 * 5.0 - 1.0 * 3.0, 1e-9);
}

TEST(LearningSpace, VelocityJoinsTheStateWhenAsked) {
  LearningParams p;
  p.velocity_levels = 3;
  p.velocity_limit_m_s = 0.3;
  const LearningSpace space(p, 0.4);
  EXPECT_TRUE(space.uses_velocity());
  EXPECT_EQ(space.states(), 15);
  EXPECT_EQ(space.state_of(Observation{0.0, 0.21, 0.25}), 2 * 3 + 2);
  EXPECT_EQ(space.state_of(Observation{0.0, 0.21, -0.25}), 2 * 3 + 0);
}

}  // namespace
}  // namespace qbeam
