#pragma once
/// @file JSON forms of core types, in the edge units (cm, degrees) with the unit in every name.

#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/mlp.hpp"

namespace qbeam::api {

/// Every key of `table` with its value in the edge unit: numbers, booleans, choice names.
template <class Config>
nlohmann::json params_to_json(const ParamTable<Config>& table, const Config& config) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& binding : table.bindings()) {
    const double value = table.get_edge(config, binding);
    auto& slot = out[std::string(binding.spec.key)];
    switch (binding.spec.kind) {
      case ParamKind::kBoolean:
        slot = value != 0.0;
        break;
      case ParamKind::kChoice:
        slot = format_param_value(binding.spec, value);
        break;
      case ParamKind::kInteger:
        slot = static_cast<std::int64_t>(std::llround(value));
        break;
      case ParamKind::kReal:
        slot = value;
        break;
    }
  }
  return out;
}

/// Every declared key with its value in the edge unit ({"plant.beam_length_cm": 40, ...}).
nlohmann::json config_to_json(const ExperimentConfig& config);
/// The metrics of one run; settling fields are null when the run did not settle.
nlohmann::json metrics_to_json(const StepMetrics& metrics);
/// The network with its normalisation (schema in docs/EXPERIMENT.md).
nlohmann::json network_to_json(const Mlp& net);
/// The names of a network's inputs, which say where they come from: ["position_m"] or
/// ["position_m", "velocity_m_s"] on the readings; ["estimated_position_m",
/// "estimated_velocity_m_s", "estimated_beam_angle_rad"] on the observer (three inputs).
nlohmann::json network_input_names(int inputs);
/// {generations, trials, validation_return_before, validation_return_after, kept}: what refining
/// a fitted network in simulated trials did (all 0 and false when it did not run).
nlohmann::json refine_to_json(const RefineReport& refine);
/// Reads a network written by network_to_json, checking everything: the format, the input names
/// (`expected_inputs` of them), sizes (1–256 hidden units), ranges (finite, hi > lo) and that every
/// weight is a finite number. On failure returns nothing and sets `error` to a sentence naming
/// the field, e.g. "w1[3][0]: not a finite number".
std::optional<Mlp> network_from_json(const nlohmann::json& j, int expected_inputs,
                                     std::string& error);

/// A Q table with its visit counts: {"format": "qbeam-q-1", "states", "actions", "values",
/// "visits"}, rows = states.
nlohmann::json q_table_to_json(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);
/// Reads a Q table of the expected shape, every entry a finite value with a whole, non-negative
/// visit count; returns the sentence naming what was wrong, or nothing.
std::optional<std::string> q_table_from_json(const nlohmann::json& j, Eigen::Index states,
                                             Eigen::Index actions, Eigen::MatrixXd& q,
                                             Eigen::MatrixXi& visits);

/// The Q table as GET /q serves it and PUT /q takes it: q_table_to_json's fields and the grid and
/// period it was learned on (`position_levels`, `velocity_levels`, `state_edges_cm`,
/// `action_angles_deg`, `velocity_edges_cm_s` when the state has velocity, `period_s`).
nlohmann::json q_document_to_json(const LearningSpace& space, const LearningParams& learn,
                                  const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);
/// Where a Q document's grid or period (those of the fields it has) differs from `space`'s and
/// `learn`'s: the sentence naming the field and the first difference, or nothing. A table
/// learned with other angles or state edges would drive the wrong angle from the right state
/// index; one learned at another period holds values of other transitions.
std::optional<std::string> q_grid_mismatch(const nlohmann::json& j, const LearningSpace& space,
                                           const LearningParams& learn);

/// The whole experiment result (schema in docs/EXPERIMENT.md); trajectories are left to the CSVs.
nlohmann::json experiment_to_json(const ExperimentResult& result);

}  // namespace qbeam::api
