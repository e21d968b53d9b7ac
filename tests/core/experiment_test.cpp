#include "qbeam/core/experiment.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "qbeam/api/json_codec.hpp"

namespace qbeam {
namespace {

ExperimentConfig preset(const char* name, std::int64_t seed) {
  ExperimentConfig config;
  EXPECT_FALSE(apply_preset(config, name));
  config.run.seed = seed;
  return config;
}

TEST(Experiment, SameSeedGivesIdenticalResults) {
  const auto a = api::experiment_to_json(run_experiment(preset("paper", 4))).dump();
  const auto b = api::experiment_to_json(run_experiment(preset("paper", 4))).dump();
  const auto c = api::experiment_to_json(run_experiment(preset("paper", 5))).dump();
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(Experiment, OnTheCalibrationSeedsTheTabularControllerHoldsTheBallAndTrialsEndSettled) {
  // The friction was calibrated on seeds 1-20 (docs/MODEL.md): most tabular controllers from
  // 5 cm settle and hold in the goal state (17 of 20). With a breakaway friction that holds a
  // resting ball in the goal, nearly every learning trial ends by settling too (19.8 of 20 on
  // average; the paper: 14) — the one figure of the paper this model does not reproduce.
  int settled_trials = 0;
  int tabular_held = 0;
  for (int seed = 1; seed <= 20; ++seed) {
    const ExperimentResult r = run_experiment(preset("paper", seed));
    ASSERT_EQ(r.trials.size(), 20U);
    for (const auto& t : r.trials) {
      ASSERT_TRUE(t.ended == TrialEnd::kSettled || t.iterations == 1000);
      ASSERT_EQ(t.trajectory.size(), static_cast<std::size_t>(t.iterations) + 1);
    }
    settled_trials += r.settled_trials;
    tabular_held += r.evaluations[0].goal_band.settled ? 1 : 0;
  }
  EXPECT_GE(settled_trials, 18 * 20);
  EXPECT_GE(tabular_held, 15);
}

TEST(Experiment, PaperQValuesAreHighestAroundTheDesiredState) {
  // The paper (Fig. 6): "the Q-values are high around the desired state".
  const ExperimentResult r = run_experiment(preset("paper", 1));
  const double goal = r.q.row(2).maxCoeff();
  for (int s : {0, 1, 3, 4}) {
    EXPECT_GT(goal, r.q.row(s).maxCoeff()) << "state " << s;
  }
  // The network was fitted to those five points.
  EXPECT_LT(r.fit.rmse, 0.5 * kRadPerDeg);
}

TEST(Experiment, EveryControllerIsEvaluatedFromTheSameStart) {
  const ExperimentResult r = run_experiment(preset("paper", 1));
  ASSERT_EQ(r.evaluations.size(), 4U);
  for (const auto& e : r.evaluations) {
    ASSERT_EQ(e.response.size(), 120U);
    EXPECT_NEAR(e.response.front().position_m, 0.05, 0.003) << e.name;
  }
  // Same noise stream: identical first readings.
  EXPECT_EQ(r.evaluations[0].response[0].position_m, r.evaluations[1].response[0].position_m);
}

TEST(Experiment, FinePresetNetworkMeetsItsTargetOnMostSeeds) {
  // Target: from a 15 cm start to 20 cm, within ±1 cm in under 2 s, overshoot under 5 %, steady-
  // state error under 0.3 cm, judged on the simulated ball (a noise peak of the readings is no
  // overshoot), and an ITAE on the readings within 1.3× the LQR's. The refined network, on the
  // observer (net.inputs=observer), meets the whole target on 7 of seeds 1-8 (seed 1 overshoots
  // by 5.03 %); the README and tests/bench/fine_network.py have seeds 1-16 (15 met, ITAE on the
  // readings 1.09× the LQR's, median) and the held-out 17-116 (99 met).
#if defined(QBEAM_ASAN)
  constexpr int kSeeds = 2;  // the code under ASan; the figures are the release build's
#else
  constexpr int kSeeds = 8;
#endif
  int met = 0;
  std::vector<double> itae_ratio;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    const ExperimentResult r = run_experiment(preset("fine", seed));
    EXPECT_EQ(r.refine.generations, 100);
    const auto& network = r.evaluations[1];
    const auto& lqr = r.evaluations[3];
    ASSERT_EQ(network.name, "network");
    ASSERT_EQ(lqr.name, "lqr");
    const StepMetrics& m = network.ball_band;
    const bool ok = m.settled && m.settling_time_s < 2.0 && m.overshoot_pct < 5.0 &&
                    std::abs(m.steady_state_error_m) < 0.003 && !network.reached_end_stop;
    met += ok ? 1 : 0;
    itae_ratio.push_back(network.tight_band.itae_m_s2 / lqr.tight_band.itae_m_s2);
    EXPECT_NEAR(network.tight_band.settled_position_m, 0.20, 0.01) << "seed " << seed;
  }
  EXPECT_GE(met, kSeeds - 1);
  std::sort(itae_ratio.begin(), itae_ratio.end());
  EXPECT_LE(0.5 * (itae_ratio[(kSeeds - 1) / 2] + itae_ratio[kSeeds / 2]), 1.3);
}

TEST(Experiment, LightFrictionRigDefeatsThePapersScheme) {
  // Five position-only states cannot hold a lightly damped ball in the 8 cm goal state.
  const ExperimentResult r = run_experiment(preset("light-friction", 1));
  EXPECT_LE(r.settled_trials, 2);
}

}  // namespace
}  // namespace qbeam
