#include "qbeam/api/json_codec.hpp"

#include <gtest/gtest.h>

namespace qbeam {
namespace {

TEST(JsonCodec, ConfigUsesEdgeUnitsAndNames) {
  const auto j = api::config_to_json(ExperimentConfig{});
  EXPECT_DOUBLE_EQ(j.at("plant.beam_length_cm").get<double>(), 40.0);
  EXPECT_DOUBLE_EQ(j.at("learn.action_limit_deg").get<double>(), 20.0);
  EXPECT_EQ(j.at("learn.update").get<std::string>(), "paper");
  EXPECT_EQ(j.at("learn.trials").get<int>(), 20);
  EXPECT_EQ(j.size(), experiment_params().bindings().size());
}

TEST(JsonCodec, ExperimentResultHasTheDocumentedFields) {
  ExperimentConfig config;
  config.learn.trials = 2;
  config.learn.max_iterations = 50;
  const auto j = api::experiment_to_json(run_experiment(config));
  EXPECT_EQ(j.at("format"), "qbeam-experiment-1");
  ASSERT_EQ(j.at("trials").size(), 2U);
  for (const auto& t : j.at("trials")) {
    EXPECT_TRUE(t.at("ended") == "settled" || t.at("ended") == "max_iterations");
    EXPECT_TRUE(t.at("iterations").is_number_integer());
  }
  EXPECT_EQ(j.at("q").at("values").size(), 5U);
  EXPECT_EQ(j.at("q").at("values")[0].size(), 10U);
  EXPECT_EQ(j.at("q").at("state_edges_cm").size(), 6U);
  EXPECT_EQ(j.at("policy").at("angle_deg").size(), 5U);
  for (const char* name : {"tabular", "network", "pid", "lqr"}) {
    const auto& e = j.at("evaluation").at(name);
    for (const char* field : {"iterations", "settling_time_s", "settled_position_cm",
                              "overshoot_pct", "oscillation_pp_cm", "iae"}) {
      EXPECT_TRUE(e.contains(field)) << name << "." << field;
    }
    EXPECT_EQ(e.at("settled").get<bool>(), !e.at("iterations").is_null());
  }
  const auto& net = j.at("network").at("weights");
  EXPECT_EQ(net.at("hidden_units"), 10);
  EXPECT_EQ(net.at("w1").size(), 10U);
  EXPECT_EQ(net.at("inputs").size(), 1U);
}

}  // namespace
}  // namespace qbeam
