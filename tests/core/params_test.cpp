#include "qbeam/core/params.hpp"

#include <gtest/gtest.h>

#include <set>

#include "qbeam/core/experiment_config.hpp"

namespace qbeam {
namespace {

const auto& table() { return experiment_params(); }

TEST(Params, DefaultsAreThePapersProtocol) {
  const ExperimentConfig c;
  EXPECT_EQ(c.learn.position_levels, 5);
  EXPECT_EQ(c.learn.action_levels, 10);
  EXPECT_DOUBLE_EQ(c.learn.action_limit_rad, 20.0 * kRadPerDeg);
  EXPECT_DOUBLE_EQ(c.learn.gamma, 0.99);
  EXPECT_DOUBLE_EQ(c.learn.setpoint_m, 0.20);
  EXPECT_DOUBLE_EQ(c.learn.reward_per_m, 100.0 / 0.01);
  EXPECT_EQ(c.learn.trials, 20);
  EXPECT_EQ(c.learn.max_iterations, 1000);
  EXPECT_DOUBLE_EQ(c.learn.period_s, 0.3192);
  EXPECT_EQ(c.learn.update, UpdateRule::kPaper);
  EXPECT_EQ(c.learn.selection, Selection::kGreedy);
  EXPECT_DOUBLE_EQ(c.plant.beam_length_m, 0.40);
}

TEST(Params, EveryKeyIsUniqueDocumentedAndItsDefaultInBounds) {
  std::set<std::string_view> keys;
  for (const auto& b : table().bindings()) {
    EXPECT_TRUE(keys.insert(b.spec.key).second) << b.spec.key;
    EXPECT_FALSE(b.spec.doc.empty()) << b.spec.key;
    EXPECT_LE(b.spec.min_value, b.spec.default_value) << b.spec.key;
    EXPECT_GE(b.spec.max_value, b.spec.default_value) << b.spec.key;
    // The struct's default is the declared default, converted to SI.
    const ExperimentConfig c;
    EXPECT_NEAR(b.get_si(c), b.spec.default_value * b.spec.si_per_unit,
                1e-12 * std::abs(b.spec.default_value * b.spec.si_per_unit))
        << b.spec.key;
  }
}

TEST(Params, SetConvertsEdgeUnitsToSi) {
  ExperimentConfig c;
  ASSERT_FALSE(table().set(c, "plant.beam_length_cm", "50"));
  EXPECT_DOUBLE_EQ(c.plant.beam_length_m, 0.5);
  ASSERT_FALSE(table().set(c, "learn.action_limit_deg", "10"));
  EXPECT_DOUBLE_EQ(c.learn.action_limit_rad, 10.0 * kRadPerDeg);
  ASSERT_FALSE(table().set(c, "learn.selection", "boltzmann"));
  EXPECT_EQ(c.learn.selection, Selection::kBoltzmann);
  ASSERT_FALSE(table().set(c, "learn.trials", "7"));
  EXPECT_EQ(c.learn.trials, 7);
}

TEST(Params, ErrorsNameTheKeyTheValueAndTheRule) {
  ExperimentConfig c;
  const ExperimentConfig before = c;
  EXPECT_EQ(*table().set(c, "plant.nope", "1"), "unknown key 'plant.nope'");
  EXPECT_EQ(*table().set(c, "learn.gamma", "abc"), "learn.gamma: 'abc' is not a finite number");
  EXPECT_EQ(*table().set(c, "learn.gamma", "1.5"), "learn.gamma: 1.5 is outside [0, 1]");
  EXPECT_EQ(*table().set(c, "plant.beam_length_cm", "5"),
            "plant.beam_length_cm: 5 is outside [10, 200] cm");
  EXPECT_EQ(*table().set(c, "learn.trials", "2.5"), "learn.trials: '2.5' is not a whole number");
  EXPECT_EQ(*table().set(c, "learn.gamma", "nan"), "learn.gamma: 'nan' is not a finite number");
  EXPECT_EQ(*table().set(c, "learn.gamma", ""), "learn.gamma: '' is not a finite number");
  EXPECT_EQ(*table().set(c, "learn.update", "fast"),
            "learn.update: 'fast' is not one of paper, alpha");
  EXPECT_EQ(c.learn.gamma, before.learn.gamma);
  EXPECT_EQ(c.learn.trials, before.learn.trials);
}

TEST(Params, ApplyNeedsKeyEqualsValue) {
  ExperimentConfig c;
  const std::vector<std::string> bad{"learn.trials"};
  EXPECT_EQ(*table().apply(c, bad), "'learn.trials' is not of the form key=value");
  const std::vector<std::string> good{"learn.trials=3", "learn.gamma=0.9"};
  EXPECT_FALSE(table().apply(c, good));
  EXPECT_EQ(c.learn.trials, 3);
  EXPECT_DOUBLE_EQ(c.learn.gamma, 0.9);
}

TEST(Presets, KnownPresetsApplyAndUnknownOnesAreNamed) {
  ExperimentConfig c;
  for (const auto& preset : presets()) {
    EXPECT_FALSE(apply_preset(c, preset.name)) << preset.name;
    EXPECT_FALSE(validate(c)) << preset.name;
  }
  EXPECT_EQ(*apply_preset(c, "nope"),
            "unknown preset 'nope' (known: paper, fine, light-friction, paper-rig)");
  ASSERT_FALSE(apply_preset(c, "fine"));
  EXPECT_EQ(c.learn.velocity_levels, 15);
}

TEST(Validate, ChecksBetweenKeys) {
  ExperimentConfig c;
  c.learn.setpoint_m = 0.5;
  EXPECT_EQ(validate(c)->substr(0, 17), "learn.setpoint_cm");
  c = ExperimentConfig{};
  c.learn.start_min_m = 0.3;
  c.learn.start_max_m = 0.2;
  EXPECT_EQ(*validate(c), "learn.start_min_cm: larger than learn.start_max_cm");
  // The paper's state has no velocity, and the observer's network is fitted over two.
  c = ExperimentConfig{};
  c.net.inputs = NetworkInputs::kObserver;
  EXPECT_EQ(validate(c)->substr(0, 47), "net.inputs: observer needs a velocity in the st");
}

}  // namespace
}  // namespace qbeam
