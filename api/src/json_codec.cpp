#include "qbeam/api/json_codec.hpp"

#include <cmath>
#include <string>

namespace qbeam::api {
namespace {

using nlohmann::json;

constexpr double kCmPerM = 100.0;
constexpr double kDegPerRad = 180.0 / kPi;

json nullable(bool present, double value) { return present ? json(value) : json(nullptr); }

}  // namespace

json config_to_json(const ExperimentConfig& config) {
  json out = json::object();
  const auto& table = experiment_params();
  for (const auto& binding : table.bindings()) {
    const double value = table.get_edge(config, binding);
    switch (binding.spec.kind) {
      case ParamKind::kBoolean:
        out[std::string(binding.spec.key)] = value != 0.0;
        break;
      case ParamKind::kChoice:
        out[std::string(binding.spec.key)] = format_param_value(binding.spec, value);
        break;
      case ParamKind::kInteger:
        out[std::string(binding.spec.key)] = static_cast<std::int64_t>(std::llround(value));
        break;
      case ParamKind::kReal:
        out[std::string(binding.spec.key)] = value;
        break;
    }
  }
  return out;
}

json metrics_to_json(const StepMetrics& m) {
  return json{
      {"settled", m.settled},
      {"iterations", m.settled ? json(m.settle_index) : json(nullptr)},
      {"settling_time_s", nullable(m.settled, m.settling_time_s)},
      {"settled_position_cm", m.settled_position_m * kCmPerM},
      {"steady_state_error_cm", m.steady_state_error_m * kCmPerM},
      {"overshoot_pct", m.overshoot_pct},
      {"oscillation_pp_cm", nullable(m.settled, m.oscillation_pp_m * kCmPerM)},
      {"iae", m.iae_m_s * kCmPerM},
      {"itae", m.itae_m_s2 * kCmPerM},
  };
}

json network_to_json(const Mlp& net) {
  json input_ranges = json::array();
  for (int i = 0; i < net.inputs(); ++i) {
    input_ranges.push_back({net.input_lo(i), net.input_hi(i)});
  }
  json w1 = json::array();
  for (int j = 0; j < net.hidden(); ++j) {
    json row = json::array();
    for (int i = 0; i < net.inputs(); ++i) {
      row.push_back(net.w1()(j, i));
    }
    w1.push_back(row);
  }
  std::vector<double> b1(net.b1().data(), net.b1().data() + net.b1().size());
  std::vector<double> w2(net.w2().data(), net.w2().data() + net.w2().size());
  json inputs = json::array({"position_m"});
  if (net.inputs() > 1) {
    inputs.push_back("velocity_m_s");
  }
  return json{{"format", "qbeam-mlp-1"},
              {"inputs", inputs},
              {"output", "angle_rad"},
              {"hidden_units", net.hidden()},
              {"activation", "tanh"},
              {"input_ranges", input_ranges},
              {"output_range", {net.output_lo(), net.output_hi()}},
              {"w1", w1},
              {"b1", b1},
              {"w2", w2},
              {"b2", net.b2()}};
}

json experiment_to_json(const ExperimentResult& result) {
  json trials = json::array();
  for (const auto& trial : result.trials) {
    trials.push_back({{"trial", trial.index + 1},
                      {"start_cm", trial.start_m * kCmPerM},
                      {"iterations", trial.iterations},
                      {"ended", kTrialEndNames[static_cast<std::size_t>(trial.ended)]},
                      {"return", trial.trial_return},
                      {"epsilon", trial.epsilon}});
  }
  json q_values = json::array();
  json visits = json::array();
  for (Eigen::Index s = 0; s < result.q.rows(); ++s) {
    json row = json::array();
    json count_row = json::array();
    for (Eigen::Index a = 0; a < result.q.cols(); ++a) {
      row.push_back(result.q(s, a));
      count_row.push_back(result.visits(s, a));
    }
    q_values.push_back(row);
    visits.push_back(count_row);
  }
  json angles_deg = json::array();
  for (double a : result.action_angles_rad) {
    angles_deg.push_back(a * kDegPerRad);
  }
  json edges_cm = json::array();
  for (double e : result.state_edges_m) {
    edges_cm.push_back(e * kCmPerM);
  }
  json policy_angle = json::array();
  json policy_action = json::array();
  for (std::size_t s = 0; s < result.policy.action.size(); ++s) {
    const bool visited = result.policy.action[s] >= 0;
    policy_action.push_back(visited ? json(result.policy.action[s]) : json(nullptr));
    policy_angle.push_back(visited ? json(result.policy.angle_rad[s] * kDegPerRad) : json(nullptr));
  }
  json curve_x = json::array();
  json curve_angle = json::array();
  for (const auto& [x, angle] : result.network_curve) {
    curve_x.push_back(x * kCmPerM);
    curve_angle.push_back(angle * kDegPerRad);
  }
  json evaluation = json::object();
  for (const auto& e : result.evaluations) {
    json entry = metrics_to_json(e.goal_band);
    entry["tight_band"] = metrics_to_json(e.tight_band);
    evaluation[e.name] = entry;
  }
  const int velocity_levels = result.config.learn.velocity_levels;
  return json{
      {"format", "qbeam-experiment-1"},
      {"seed", result.config.run.seed},
      {"config", config_to_json(result.config)},
      {"trials", trials},
      {"settled_trials", result.settled_trials},
      {"q",
       {{"states", result.q.rows()},
        {"actions", result.q.cols()},
        {"position_levels", result.config.learn.position_levels},
        {"velocity_levels", velocity_levels},
        {"state_edges_cm", edges_cm},
        {"action_angles_deg", angles_deg},
        {"values", q_values},
        {"visits", visits},
        {"model_sweeps", result.model_sweeps}}},
      {"policy", {{"action", policy_action}, {"angle_deg", policy_angle}}},
      {"network",
       {{"fit_rmse_deg", result.fit.rmse * kDegPerRad},
        {"fit_max_error_deg", result.fit.max_abs_error * kDegPerRad},
        {"fit_iterations", result.fit.iterations},
        {"curve", {{"position_cm", curve_x}, {"angle_deg", curve_angle}}},
        {"weights", network_to_json(result.network)}}},
      {"evaluation", evaluation},
  };
}

}  // namespace qbeam::api
