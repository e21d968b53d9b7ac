#include "qbeam/core/q_agent.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace qbeam {
namespace {

LearningParams paper() { return LearningParams{}; }

TEST(QAgent, PaperRuleIsEquationEightWorkedByHand) {
  // 2 states × 2 actions, γ = 0.99. Q(1,·) = [−50, −10] set first, then a sample in state 0.
  QAgent agent(2, 2, paper(), 1);
  agent.update(1, 0, -50.0, 1);  // Q(1,0) := −50 + 0.99·max(0, 0)       = −50
  agent.update(1, 1, -10.0, 1);  // Q(1,1) := −10 + 0.99·max(−50, 0)     = −10
  EXPECT_DOUBLE_EQ(agent.q()(1, 0), -50.0);
  EXPECT_DOUBLE_EQ(agent.q()(1, 1), -10.0);
  agent.update(0, 1, -400.0, 1);  // Q(0,1) := −400 + 0.99·max(−50, −10) = −409.9
  EXPECT_DOUBLE_EQ(agent.q()(0, 1), -400.0 + 0.99 * -10.0);
  // The paper's rule replaces Q: a second sample does not average.
  agent.update(0, 1, -100.0, 1);
  EXPECT_DOUBLE_EQ(agent.q()(0, 1), -100.0 + 0.99 * -10.0);
  EXPECT_EQ(agent.visits()(0, 1), 2);
  EXPECT_EQ(agent.updates(), 4);
}

TEST(QAgent, AlphaRuleMovesPartWay) {
  LearningParams p = paper();
  p.update = UpdateRule::kAlpha;
  p.alpha = 0.25;
  p.gamma = 0.5;
  QAgent agent(1, 1, p, 1);
  agent.update(0, 0, -8.0, 0);  // target −8 + 0.5·0 = −8 → Q = 0.25·−8 = −2
  EXPECT_DOUBLE_EQ(agent.q()(0, 0), -2.0);
  agent.update(0, 0, -8.0, 0);  // target −8 + 0.5·−2 = −9 → Q = −2 + 0.25·(−9 + 2) = −3.75
  EXPECT_DOUBLE_EQ(agent.q()(0, 0), -3.75);
}

TEST(QAgent, GreedyTieBreakFirstTakesTheLowestIndex) {
  QAgent agent(1, 4, paper(), 1);
  EXPECT_EQ(agent.select(0), 0);  // all zero
  agent.update(0, 0, -1.0, 0);
  EXPECT_EQ(agent.select(0), 1);  // the paper's greedy rule explores untried actions in order
}

TEST(QAgent, GreedyTieBreakRandomSpreadsOverTheTiedActions) {
  LearningParams p = paper();
  p.tie_break = TieBreak::kRandom;
  QAgent agent(1, 4, p, 9);
  agent.update(0, 2, -1.0, 0);   // action 2 is worse; 0, 1, 3 tie at ≈ −0.0
  int counts[4] = {0, 0, 0, 0};  // NOLINT(cppcoreguidelines-avoid-c-arrays)
  Eigen::MatrixXd q = agent.q();
  q(0, 0) = q(0, 1) = q(0, 3) = 0.0;
  agent.set_q(q);
  for (int i = 0; i < 3000; ++i) {
    ++counts[agent.select(0)];
  }
  EXPECT_EQ(counts[2], 0);
  for (int a : {0, 1, 3}) {
    EXPECT_NEAR(counts[a], 1000, 100);
  }
}

TEST(QAgent, EpsilonGreedyExploresAtTheRateAsked) {
  LearningParams p = paper();
  p.selection = Selection::kEpsilonGreedy;
  QAgent agent(1, 5, p, 11);
  Eigen::MatrixXd q = Eigen::MatrixXd::Constant(1, 5, -10.0);
  q(0, 3) = 0.0;
  agent.set_q(q);
  agent.set_exploration(0.2, 1.0);
  constexpr int kN = 20000;
  int greedy = 0;
  for (int i = 0; i < kN; ++i) {
    greedy += agent.select(0) == 3 ? 1 : 0;
  }
  // P(best) = 1 − ε + ε/m = 0.84; the standard error at n = 20000 is 0.0026.
  EXPECT_NEAR(static_cast<double>(greedy) / kN, 0.84, 0.01);
}

TEST(QAgent, BoltzmannFollowsTheSoftmax) {
  LearningParams p = paper();
  p.selection = Selection::kBoltzmann;
  QAgent agent(1, 2, p, 5);
  Eigen::MatrixXd q(1, 2);
  q << 0.0, -std::log(3.0);  // with T = 1: p = [3/4, 1/4]
  agent.set_q(q);
  agent.set_exploration(0.0, 1.0);
  constexpr int kN = 20000;
  int first = 0;
  for (int i = 0; i < kN; ++i) {
    first += agent.select(0) == 0 ? 1 : 0;
  }
  EXPECT_NEAR(static_cast<double>(first) / kN, 0.75, 0.01);
}

TEST(QAgent, ValueIterationSolvesAToyMdpWithAKnownAnswer) {
  // Two states. In state 0, action 0 stays (reward −1), action 1 moves to state 1 (reward −1).
  // State 1 is absorbing with reward 0 for either action. With γ = 0.9:
  //   Q(1,·) = 0, Q(0,1) = −1, Q(0,0) = −1 + 0.9·max(Q(0,·)) = −1.9.
  LearningParams p = paper();
  p.model = ModelUse::kRefine;
  p.gamma = 0.9;
  QAgent agent(2, 2, p, 1);
  for (int i = 0; i < 3; ++i) {
    agent.update(0, 0, -1.0, 0);
    agent.update(0, 1, -1.0, 1);
    agent.update(1, 0, 0.0, 1);
    agent.update(1, 1, 0.0, 1);
  }
  const int sweeps = agent.model_value_iteration(1000, 1e-12);
  EXPECT_LT(sweeps, 1000);
  EXPECT_NEAR(agent.q()(0, 1), -1.0, 1e-9);
  EXPECT_NEAR(agent.q()(0, 0), -1.9, 1e-9);
  EXPECT_NEAR(agent.q()(1, 0), 0.0, 1e-9);
  EXPECT_EQ(agent.greedy_first(0), 1);
}

TEST(QAgent, ValueIterationUsesTheEstimatedTransitionProbabilities) {
  // One action from state 0 leads to state 1 (Q = −10 fixed by an unvisited pair) 3 times in 4
  // and back to itself once: Q(0,0) = −1 + γ(¾·V(1) + ¼·V(0)) with V(1) = 0 → fixed point.
  LearningParams p = paper();
  p.model = ModelUse::kSeed;
  p.gamma = 0.5;
  QAgent agent(2, 1, p, 1);
  agent.update(0, 0, -1.0, 1);
  agent.update(0, 0, -1.0, 1);
  agent.update(0, 0, -1.0, 1);
  agent.update(0, 0, -1.0, 0);
  agent.update(1, 0, 0.0, 1);
  agent.model_value_iteration(10000, 1e-13);
  // Q = −1 + 0.5·(0.25·Q) → Q = −1 / (1 − 0.125)
  EXPECT_NEAR(agent.q()(0, 0), -1.0 / 0.875, 1e-9);
}

TEST(QAgent, ModelIsRequiredForValueIteration) {
  QAgent agent(2, 2, paper(), 1);
  EXPECT_THROW(agent.model_value_iteration(10, 1e-6), std::logic_error);
}

TEST(QAgent, SetQRefusesAnotherShape) {
  QAgent agent(5, 10, paper(), 1);
  EXPECT_THROW(agent.set_q(Eigen::MatrixXd::Zero(10, 5)), std::invalid_argument);
}

}  // namespace
}  // namespace qbeam
