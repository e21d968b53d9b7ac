#include "qbeam/core/experiment.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/network_controller.hpp"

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

TEST(Experiment, UntilTrialsIsThePapersSingleSessionWithNoGate) {
  const ExperimentResult r = run_experiment(preset("paper", 4));
  EXPECT_EQ(r.rounds.rounds, 1);
  EXPECT_EQ(r.rounds.restarts, 0);
  EXPECT_EQ(r.rounds.trials, 20);
  EXPECT_EQ(r.trials.size(), 20U);
  EXPECT_EQ(r.rounds.tabular.starts, 0);  // no gate in the paper's protocol
}

TEST(Experiment, UntilGateLearnsRoundsUntilALearnedControllerPassesAndItsFirstRoundIsThePapers) {
  // Seeds whose 20 paper trials fail the gate: learning goes on, Q carried over, until the
  // tabular or the network controller settles and holds from every start. The first round is
  // exactly the paper's session of the same seed.
  int went_on = 0;
  for (int seed = 1; seed <= 12; ++seed) {
    ExperimentConfig config = preset("paper", seed);
    const ExperimentResult paper = run_experiment(config);
    config.learn.until = LearnUntil::kGate;
    const ExperimentResult r = run_experiment(config);
    const LearningSpace space(config.learn, config.plant.beam_length_m);
    TabularController tabular(space, r.policy);
    NetworkController network = make_network_controller(config, r.network);
    const GateResult t = gate_test(config, space, tabular, "tabular");
    const GateResult n = gate_test(config, space, network, "network");
    EXPECT_EQ(t.passed, r.rounds.tabular.passed) << seed;  // what it reports is what it installs
    EXPECT_EQ(n.passed, r.rounds.network.passed) << seed;
    EXPECT_EQ(r.rounds.passed_by.empty(), !t.passed && !n.passed) << seed;
    EXPECT_EQ(r.rounds.trials, 20 * r.rounds.rounds) << seed;
    EXPECT_LE(r.rounds.rounds, config.learn.max_rounds);
    EXPECT_EQ(r.rounds.restarts, (r.rounds.rounds - 1) / config.learn.restart_rounds) << seed;
    EXPECT_EQ(static_cast<int>(r.trials.size()), r.rounds.trials_of_q) << seed;
    double plant_s = 0.0;
    for (std::size_t k = 0; k < r.trials.size(); ++k) {
      plant_s += r.trials[k].iterations * config.learn.period_s;
      // The rounds after the first end a trial after learn.later_max_iterations (200).
      if (k >= 20 || r.rounds.restarts > 0) {
        EXPECT_LE(r.trials[k].iterations, config.learn.later_max_iterations) << seed << " " << k;
      }
    }
    if (r.rounds.restarts == 0) {  // every trial learned this Q: the plant time is theirs
      EXPECT_NEAR(r.rounds.plant_s, plant_s, 1e-6) << seed;
    } else {
      EXPECT_GT(r.rounds.plant_s, plant_s) << seed;
    }
    if (r.rounds.rounds == 1) {
      EXPECT_EQ(r.q, paper.q) << seed;
    } else {
      ++went_on;
      for (std::size_t k = 0; k < 20 && r.rounds.restarts == 0; ++k) {
        EXPECT_EQ(r.trials[k].start_m, paper.trials[k].start_m) << seed;
        EXPECT_EQ(r.trials[k].iterations, paper.trials[k].iterations) << seed;
      }
    }
  }
  EXPECT_GT(went_on, 0);  // some of these seeds need more than the paper's 20 trials
}

TEST(Experiment, UntilGateStopsAtMaxRoundsAndStartsAFreshQEveryRestartRounds) {
  // A rig the paper's scheme cannot hold (light friction, LightFrictionRigDefeatsThePapersScheme):
  // the cap ends it, with a fresh Q at rounds 3 and 5, and says nothing passed.
  ExperimentConfig config = preset("light-friction", 3);
  config.learn.until = LearnUntil::kGate;
  config.learn.max_rounds = 5;
  config.learn.restart_rounds = 2;
  const ExperimentResult r = run_experiment(config);
  ASSERT_EQ(r.rounds.passed_by, "") << "passed after " << r.rounds.rounds << " rounds";
  EXPECT_EQ(r.rounds.rounds, 5);
  EXPECT_EQ(r.rounds.restarts, 2);
  EXPECT_EQ(r.rounds.trials, 100);
  EXPECT_EQ(r.rounds.trials_of_q, 20);  // the last fresh Q learned one round
  EXPECT_EQ(r.trials.size(), 20U);
  EXPECT_FALSE(r.rounds.tabular.passed);
  EXPECT_FALSE(r.rounds.network.passed);
  // A restart's Q learns from its own seed: the same config gives the same rounds.
  EXPECT_EQ(api::experiment_to_json(run_experiment(config)).dump(),
            api::experiment_to_json(r).dump());
  EXPECT_NE(restart_seed(config, 1), restart_seed(config, 2));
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

TEST(Experiment, SamplesPerStateFitTheNetworkToTheGreedyPolicyInsideEachStateNotOnlyAtItsCentre) {
  // A step policy over the paper's five states: fitted on the five centres, the network
  // interpolates between them; fitted on eight points per state it follows each step.
  ExperimentConfig config;
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  TabularPolicy policy;
  const std::vector<double> degrees{15.0, 15.0, -2.22, -15.0, -15.0};
  Eigen::MatrixXi visits = Eigen::MatrixXi::Ones(space.states(), space.actions());
  for (int s = 0; s < space.states(); ++s) {
    policy.action.push_back(0);
    policy.angle_rad.push_back(degrees[static_cast<std::size_t>(s)] * kRadPerDeg);
  }
  const auto error_inside_states = [&](int samples) {
    config.net.samples_per_state = samples;
    const Mlp network = learn_policy_network(config, space, policy, visits).network;
    double sum_deg = 0.0;
    const Grid1D& grid = space.grid().dim(0);
    for (int s = 0; s < space.states(); ++s) {
      for (const double f : {0.1, 0.3, 0.7, 0.9}) {
        std::vector<double> input(static_cast<std::size_t>(network.inputs()), 0.0);
        input[0] = grid.edge(s) + f * grid.width();
        sum_deg +=
            std::abs(network.forward(input) - policy.angle_rad[static_cast<std::size_t>(s)]) /
            kRadPerDeg;
      }
    }
    return sum_deg / (4.0 * space.states());
  };
  const double centres_deg = error_inside_states(1);
  const double dense_deg = error_inside_states(8);
  EXPECT_LT(dense_deg, 0.3 * centres_deg)
      << "centres " << centres_deg << "°, dense " << dense_deg << "°";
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
  // by 5.03 %); docs/EXPERIMENT.md and tests/bench/fine_network.py have seeds 1-16 (15 met, ITAE on
  // the readings 1.09× the LQR's, median) and the held-out 17-116 (99 met).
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
