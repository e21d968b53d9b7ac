#include "qbeam/api/json_codec.hpp"

#include <gtest/gtest.h>

#include <array>
#include <functional>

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

namespace qbeam {
namespace {

Mlp sample_net(int inputs) {
  Mlp net(inputs, 4);
  Rng rng(5);
  net.initialise(rng);
  for (int i = 0; i < inputs; ++i) {
    net.set_input_range(i, -0.1 * (i + 1), 0.4);
  }
  net.set_output_range(-0.3, 0.35);
  return net;
}

TEST(NetworkJson, RoundTrips) {
  for (int inputs : {1, 2, 3}) {
    const Mlp net = sample_net(inputs);
    std::string error;
    // Through text, as a file or an upload would carry it.
    const auto back = api::network_from_json(
        nlohmann::json::parse(api::network_to_json(net).dump()), inputs, error);
    ASSERT_TRUE(back.has_value()) << error;
    EXPECT_EQ(back->parameters(), net.parameters());
    const std::array<double, 3> x{0.13, -0.02, 0.01};
    const auto in = std::span<const double>(x.data(), static_cast<std::size_t>(inputs));
    // Ranges are stored as [lo, hi], so the normalisation is recomputed: equal to rounding.
    EXPECT_NEAR(back->forward(in), net.forward(in), 1e-12);
  }
}

TEST(NetworkJson, TheInputsNamesSayWhereTheyComeFrom) {
  EXPECT_EQ(api::network_to_json(sample_net(2))["inputs"],
            (nlohmann::json{"position_m", "velocity_m_s"}));
  EXPECT_EQ(api::network_to_json(sample_net(3))["inputs"],
            (nlohmann::json{"estimated_position_m", "estimated_velocity_m_s",
                            "estimated_beam_angle_rad"}));
  // Three inputs on the readings would mean an input the loop does not have.
  std::string error;
  EXPECT_FALSE(api::network_from_json(api::network_to_json(sample_net(3)), 2, error));
  EXPECT_EQ(error.rfind("inputs: expected", 0), 0U) << error;
}

TEST(NetworkJson, EveryDefectIsNamed) {
  const nlohmann::json good = api::network_to_json(sample_net(1));
  const auto error_of = [&](const std::function<void(nlohmann::json&)>& spoil, int inputs = 1) {
    nlohmann::json j = good;
    spoil(j);
    std::string error;
    EXPECT_FALSE(api::network_from_json(j, inputs, error).has_value());
    return error;
  };
  EXPECT_EQ(error_of([](auto& j) { j["format"] = "x"; }), "format: expected \"qbeam-mlp-1\"");
  EXPECT_EQ(error_of([](auto& j) { j.erase("b2"); }), "b2: missing");
  EXPECT_EQ(error_of([](auto& j) { j["b2"] = "1"; }), "b2: not a finite number");
  EXPECT_EQ(error_of([](auto& j) { j["w1"][3][0] = nullptr; }), "w1[3][0]: not a finite number");
  EXPECT_EQ(error_of([](auto& j) { j["w2"].push_back(1.0); }), "w2: expected an array of 4");
  EXPECT_EQ(error_of([](auto& j) { j["hidden_units"] = 1000; }),
            "hidden_units: expected a whole number from 1 to 256");
  EXPECT_EQ(error_of([](auto& j) {
              j["input_ranges"][0] = {0.4, 0.1};
            }),
            "input_ranges[0]: the upper end must exceed the lower");
  EXPECT_EQ(error_of([](auto& j) { j["activation"] = "relu"; }),
            "activation: only \"tanh\" is supported");
  EXPECT_EQ(error_of([](auto&) {}, 2),
            "inputs: expected [\"position_m\",\"velocity_m_s\"] for this grid "
            "(net.inputs=readings)");
  // A network on the readings where the daemon's read the observer: refused, by its names.
  EXPECT_EQ(error_of([](auto&) {}, 3),
            "inputs: expected [\"estimated_position_m\",\"estimated_velocity_m_s\","
            "\"estimated_beam_angle_rad\"] (net.inputs=observer)");
  EXPECT_EQ(error_of([](auto& j) { j = nlohmann::json::array(); }),
            "the network must be a JSON object");
}

}  // namespace
}  // namespace qbeam

namespace qbeam::api {
namespace {

TEST(QTableJson, RoundTripsAndNamesWhatIsMissingOrMistyped) {
  Eigen::MatrixXd q = Eigen::MatrixXd::Constant(5, 10, -1.5);
  Eigen::MatrixXi visits = Eigen::MatrixXi::Constant(5, 10, 2);
  const nlohmann::json doc = q_table_to_json(q, visits);
  Eigen::MatrixXd q2;
  Eigen::MatrixXi v2;
  ASSERT_FALSE(q_table_from_json(doc, 5, 10, q2, v2));
  EXPECT_EQ(q2, q);
  EXPECT_EQ(v2, visits);
  // Found by fuzz_q_import: a missing member or a mistyped shape is a sentence, not an exception.
  for (const char* key : {"visits", "values", "states", "format"}) {
    nlohmann::json broken = doc;
    broken.erase(key);
    std::optional<std::string> error;
    ASSERT_NO_THROW(error = q_table_from_json(broken, 5, 10, q2, v2)) << key;
    ASSERT_TRUE(error.has_value()) << key;
    EXPECT_NE(error->find(key == std::string("format") ? "format" : key), std::string::npos)
        << *error;
  }
  nlohmann::json mistyped = doc;
  mistyped["actions"] = "10";
  EXPECT_NE(q_table_from_json(mistyped, 5, 10, q2, v2).value_or("").find("actions"),
            std::string::npos);
  EXPECT_NE(q_table_from_json(doc, 4, 10, q2, v2).value_or("").find("does not match"),
            std::string::npos);
}

TEST(QTableJson, ATableOfAnotherGridOrPeriodIsNamedWhereItDiffers) {
  ExperimentConfig config;
  ASSERT_FALSE(apply_preset(config, "paper"));
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  const Eigen::MatrixXd q = Eigen::MatrixXd::Zero(space.states(), space.actions());
  const Eigen::MatrixXi visits = Eigen::MatrixXi::Zero(space.states(), space.actions());
  const nlohmann::json doc = q_document_to_json(space, config.learn, q, visits);
  EXPECT_EQ(doc.at("period_s"), config.learn.period_s);
  EXPECT_EQ(doc.at("action_angles_deg").size(), 10U);
  EXPECT_FALSE(doc.contains("velocity_edges_cm_s"));
  EXPECT_EQ(q_grid_mismatch(doc, space, config.learn), std::nullopt);
  // Without the grid's fields (a document of q_table_to_json alone) nothing is compared.
  EXPECT_EQ(q_grid_mismatch(q_table_to_json(q, visits), space, config.learn), std::nullopt);

  nlohmann::json angles = doc;
  angles["action_angles_deg"][3] = -1.0;
  EXPECT_EQ(q_grid_mismatch(angles, space, config.learn).value_or(""),
            "action_angles_deg[3]: -1.0; this daemon's is " +
                doc.at("action_angles_deg")[3].dump() +
                " deg (the table was learned on another grid)");
  nlohmann::json edges = doc;
  edges["state_edges_cm"].erase(0);
  EXPECT_EQ(q_grid_mismatch(edges, space, config.learn).value_or(""),
            "state_edges_cm: 5 entries; this daemon's grid has 6");
  nlohmann::json period = doc;
  period["period_s"] = 0.02;
  EXPECT_EQ(q_grid_mismatch(period, space, config.learn).value_or(""),
            "period_s: the table was learned at 0.02 s; this daemon's period is 0.3192 s "
            "(learn.period_s)");
  nlohmann::json velocity = doc;
  velocity["velocity_edges_cm_s"] = {-15, 0, 15};
  EXPECT_EQ(q_grid_mismatch(velocity, space, config.learn).value_or(""),
            "velocity_edges_cm_s: this daemon's state has no velocity");
}

}  // namespace
}  // namespace qbeam::api
