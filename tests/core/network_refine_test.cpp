#include "qbeam/core/network_refine.hpp"

#include <gtest/gtest.h>

#include "qbeam/core/experiment.hpp"

namespace qbeam {
namespace {

// The fine preset's fitted network, unrefined, and what it was learned with.
struct Fitted {
  ExperimentConfig config;
  Mlp network;
};

// Seed 3's, learned once for every test here (a fine session is the slow part).
Fitted fitted_fine_network() {
  static const Fitted fitted = [] {
    ExperimentConfig config;
    EXPECT_FALSE(apply_preset(config, "fine"));
    config.run.seed = 3;
    config.net.refine_generations = 0;
    ExperimentResult result = run_experiment(config);
    EXPECT_EQ(result.refine.generations, 0);
    return Fitted{config, result.network};
  }();
  return fitted;
}

TEST(NetworkRefine, OffLeavesTheFittedWeights) {
  Fitted f = fitted_fine_network();
  const LearningSpace space(f.config.learn, f.config.plant.beam_length_m);
  const Eigen::VectorXd before = f.network.parameters();
  const RefineReport report = refine_network(f.config, space, f.network, 7);
  EXPECT_EQ(report.generations, 0);
  EXPECT_EQ(report.episodes, 0);
  EXPECT_FALSE(report.kept);
  EXPECT_EQ(f.network.parameters(), before);
}

TEST(NetworkRefine, RaisesTheReturnOnTrialsItDidNotLearnFromAndIsDeterministic) {
  Fitted f = fitted_fine_network();
  f.config.net.refine_generations = 20;
  const LearningSpace space(f.config.learn, f.config.plant.beam_length_m);
  Mlp a = f.network;
  Mlp b = f.network;
  const RefineReport ra = refine_network(f.config, space, a, 7);
  const RefineReport rb = refine_network(f.config, space, b, 7);
  EXPECT_EQ(ra.generations, 20);
  // 20 generations × 16 pairs × 2 × 4 trials, and the validation trials before and after.
  EXPECT_EQ(ra.episodes, 20 * 16 * 2 * 4 + 2 * 32);
  ASSERT_TRUE(ra.kept) << ra.validation_return_before << " -> " << ra.validation_return_after;
  EXPECT_GT(ra.validation_return_after, ra.validation_return_before);
  EXPECT_NE(a.parameters(), f.network.parameters());
  EXPECT_EQ(a.parameters(), b.parameters());
  EXPECT_EQ(ra.validation_return_after, rb.validation_return_after);
}

TEST(NetworkRefine, RefinedWeightsThatScoreWorseAreNotKept) {
  // Perturbations as large as the weights themselves, with a large step: the mean wanders off and
  // scores worse on the validation trials, so the fitted weights stay.
  Fitted f = fitted_fine_network();
  f.config.net.refine_generations = 5;
  f.config.net.refine_sigma = 5.0;
  f.config.net.refine_step = 2.0;
  const LearningSpace space(f.config.learn, f.config.plant.beam_length_m);
  const Eigen::VectorXd before = f.network.parameters();
  const RefineReport report = refine_network(f.config, space, f.network, 7);
  EXPECT_EQ(report.generations, 5);
  EXPECT_LT(report.validation_return_after, report.validation_return_before);
  EXPECT_FALSE(report.kept);
  EXPECT_EQ(f.network.parameters(), before);
}

TEST(NetworkRefine, ABallHeldShortCostsTheFinalErrorWeightPerCm) {
  // A network that always commands a level beam leaves a ball placed at 15 cm where it is: 5 cm
  // short of the setpoint over the whole trial, with no overshoot. The final-error term takes
  // exactly its weight per cm of that from each validation trial's score.
  ExperimentConfig config;
  ASSERT_FALSE(apply_preset(config, "fine"));
  config.net.inputs = NetworkInputs::kReadings;
  config.learn.start_min_m = 0.15;
  config.learn.start_max_m = 0.15;
  config.net.refine_generations = 1;
  config.net.refine_pairs = 1;
  config.net.refine_starts = 1;
  config.net.refine_validation = 2;
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  Mlp level(2, 2);
  level.set_parameters(Eigen::VectorXd::Zero(level.parameter_count()));
  level.set_input_range(0, 0.0, 0.4);
  level.set_input_range(1, -0.15, 0.15);
  level.set_output_range(-0.1, 0.1);
  const auto before = [&](double per_cm) {
    ExperimentConfig c = config;
    c.net.refine_final_error_per_cm = per_cm;
    Mlp net = level;
    return refine_network(c, space, net, 7).validation_return_before;
  };
  EXPECT_NEAR(before(0.0) - before(1000.0), 1000.0 * 5.0, 1e-6);
  EXPECT_LT(before(0.0), 0.0);  // the reward of eq. (7) already counts the error each period
}

TEST(NetworkRefine, ACancelledRefinementStopsAtOnceAndKeepsTheFittedWeights) {
  Fitted f = fitted_fine_network();
  f.config.net.refine_generations = 1000;
  const LearningSpace space(f.config.learn, f.config.plant.beam_length_m);
  const Eigen::VectorXd before = f.network.parameters();
  int asked = 0;
  const RefineReport report =
      refine_network(f.config, space, f.network, 7, [&asked] { return ++asked > 3; });
  EXPECT_TRUE(report.cancelled);
  EXPECT_EQ(report.generations, 3);
  EXPECT_EQ(asked, 4);
  EXPECT_FALSE(report.kept);
  EXPECT_EQ(f.network.parameters(), before);
}

}  // namespace
}  // namespace qbeam
