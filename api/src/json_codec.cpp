#include "qbeam/api/json_codec.hpp"

#include <array>
#include <cmath>
#include <string>
#include <tuple>

#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::api {
namespace {

using nlohmann::json;

json nullable(bool present, double value) { return present ? json(value) : json(nullptr); }

}  // namespace

json config_to_json(const ExperimentConfig& config) {
  return params_to_json(experiment_params(), config);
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

json refine_to_json(const RefineReport& refine) {
  return json{{"generations", refine.generations},
              {"trials", refine.episodes},
              {"validation_return_before", refine.validation_return_before},
              {"validation_return_after", refine.validation_return_after},
              {"kept", refine.kept}};
}

json gate_result_to_json(const GateResult& g) {
  json failed = json::array();
  for (const double s : g.failed_starts_m) {
    failed.push_back(s * kCmPerM);
  }
  return json{{"passed", g.passed},
              {"starts", g.starts},
              {"settled", g.settled},
              {"end_stops", g.end_stops},
              {"failed_starts_cm", failed}};
}

/// learn.until and how it went; the gate's tests only with learn.until=gate (the paper's
/// protocol has none).
json rounds_to_json(const ExperimentResult& result) {
  const LearningRounds& r = result.rounds;
  const bool gate = result.config.learn.until == LearnUntil::kGate;
  return json{{"until", kLearnUntilNames[static_cast<std::size_t>(result.config.learn.until)]},
              {"rounds", r.rounds},
              {"restarts", r.restarts},
              {"trials", r.trials},
              {"trials_of_q", r.trials_of_q},
              {"plant_s", r.plant_s},
              {"passed_by", r.passed_by.empty() ? json(nullptr) : json(r.passed_by)},
              {"gate", gate ? json{{"tabular", gate_result_to_json(r.tabular)},
                                   {"network", gate_result_to_json(r.network)}}
                            : json(nullptr)}};
}

json network_input_names(int inputs) {
  // Three inputs are the observer's estimates (net.inputs=observer); one or two, the readings.
  if (inputs == 3) {
    return json{"estimated_position_m", "estimated_velocity_m_s", "estimated_beam_angle_rad"};
  }
  return inputs > 1 ? json{"position_m", "velocity_m_s"} : json{"position_m"};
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
  return json{{"format", "qbeam-mlp-1"},
              {"inputs", network_input_names(net.inputs())},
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

namespace {

/// Thrown inside network_from_json with the sentence for `error`.
struct Invalid {
  std::string message;
};

const json& member(const json& j, const char* name) {
  if (!j.contains(name)) {
    throw Invalid{std::string(name) + ": missing"};
  }
  return j.at(name);
}

double finite(const json& v, const std::string& where) {
  if (!v.is_number() || !std::isfinite(v.get<double>())) {
    throw Invalid{where + ": not a finite number"};
  }
  return v.get<double>();
}

const json& array_of(const json& v, std::size_t size, const std::string& where) {
  if (!v.is_array() || v.size() != size) {
    throw Invalid{where + ": expected an array of " + std::to_string(size)};
  }
  return v;
}

std::pair<double, double> range(const json& v, const std::string& where) {
  array_of(v, 2, where);
  const double lo = finite(v[0], where + "[0]");
  const double hi = finite(v[1], where + "[1]");
  if (!(hi > lo)) {
    throw Invalid{where + ": the upper end must exceed the lower"};
  }
  return {lo, hi};
}

}  // namespace

std::optional<Mlp> network_from_json(const json& j, int expected_inputs, std::string& error) {
  constexpr int kMaxHidden = 256;
  try {
    if (!j.is_object()) {
      throw Invalid{"the network must be a JSON object"};
    }
    if (member(j, "format") != "qbeam-mlp-1") {
      throw Invalid{"format: expected \"qbeam-mlp-1\""};
    }
    if (member(j, "activation") != "tanh") {
      throw Invalid{"activation: only \"tanh\" is supported"};
    }
    if (member(j, "output") != "angle_rad") {
      throw Invalid{"output: expected \"angle_rad\""};
    }
    const json expected_names = network_input_names(expected_inputs);
    if (member(j, "inputs") != expected_names) {
      throw Invalid{"inputs: expected " + expected_names.dump() +
                    (expected_inputs == 3 ? " (net.inputs=observer)"
                                          : " for this grid (net.inputs=readings)")};
    }
    const json& hidden_json = member(j, "hidden_units");
    if (!hidden_json.is_number_integer() || hidden_json.get<std::int64_t>() < 1 ||
        hidden_json.get<std::int64_t>() > kMaxHidden) {
      throw Invalid{"hidden_units: expected a whole number from 1 to 256"};
    }
    const int hidden = hidden_json.get<int>();
    const auto n_in = static_cast<std::size_t>(expected_inputs);
    const auto n_h = static_cast<std::size_t>(hidden);
    Mlp net(expected_inputs, hidden);
    const json& ranges = array_of(member(j, "input_ranges"), n_in, "input_ranges");
    for (std::size_t i = 0; i < n_in; ++i) {
      const auto [lo, hi] = range(ranges[i], "input_ranges[" + std::to_string(i) + "]");
      net.set_input_range(static_cast<int>(i), lo, hi);
    }
    const auto [out_lo, out_hi] = range(member(j, "output_range"), "output_range");
    net.set_output_range(out_lo, out_hi);
    Eigen::VectorXd p(net.parameter_count());
    Eigen::Index k = 0;
    const json& w1 = array_of(member(j, "w1"), n_h, "w1");
    for (std::size_t r = 0; r < n_h; ++r) {
      const std::string row = "w1[" + std::to_string(r) + "]";
      array_of(w1[r], n_in, row);
      for (std::size_t c = 0; c < n_in; ++c) {
        p(k++) = finite(w1[r][c], row + "[" + std::to_string(c) + "]");
      }
    }
    for (const char* name : {"b1", "w2"}) {
      const json& v = array_of(member(j, name), n_h, name);
      for (std::size_t r = 0; r < n_h; ++r) {
        p(k++) = finite(v[r], std::string(name) + "[" + std::to_string(r) + "]");
      }
    }
    p(k) = finite(member(j, "b2"), "b2");
    net.set_parameters(p);
    return net;
  } catch (const Invalid& e) {
    error = e.message;
  }
  return std::nullopt;
}

json q_table_to_json(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
  json values = json::array();
  json counts = json::array();
  for (Eigen::Index s = 0; s < q.rows(); ++s) {
    json row = json::array();
    json count_row = json::array();
    for (Eigen::Index a = 0; a < q.cols(); ++a) {
      row.push_back(q(s, a));
      count_row.push_back(visits(s, a));
    }
    values.push_back(row);
    counts.push_back(count_row);
  }
  return json{{"format", "qbeam-q-1"},
              {"states", q.rows()},
              {"actions", q.cols()},
              {"values", values},
              {"visits", counts}};
}

std::optional<std::string> q_table_from_json(const json& j, Eigen::Index states,
                                             Eigen::Index actions, Eigen::MatrixXd& q,
                                             Eigen::MatrixXi& visits) {
  if (!j.is_object() || !j.contains("format") || j.at("format") != "qbeam-q-1") {
    return "not a qbeam-q-1 document (format)";
  }
  for (const char* key : {"states", "actions"}) {
    if (!j.contains(key) || !j.at(key).is_number_integer()) {
      return std::string(key) + ": required, a whole number";
    }
  }
  for (const char* key : {"values", "visits"}) {
    if (!j.contains(key)) {
      return std::string(key) + ": required";
    }
  }
  if (j.at("states").get<std::int64_t>() != states ||
      j.at("actions").get<std::int64_t>() != actions) {
    return "shape " + std::to_string(j.at("states").get<std::int64_t>()) + "x" +
           std::to_string(j.at("actions").get<std::int64_t>()) + " does not match the grid's " +
           std::to_string(states) + "x" + std::to_string(actions);
  }
  const auto& values = j.at("values");
  const auto& counts = j.at("visits");
  if (!values.is_array() || !counts.is_array() || std::ssize(values) != states ||
      std::ssize(counts) != states) {
    return "values/visits must have one row per state";
  }
  q.resize(states, actions);
  visits.resize(states, actions);
  for (Eigen::Index s = 0; s < states; ++s) {
    const auto& row = values[static_cast<std::size_t>(s)];
    const auto& count_row = counts[static_cast<std::size_t>(s)];
    if (!row.is_array() || std::ssize(row) != actions || !count_row.is_array() ||
        std::ssize(count_row) != actions) {
      return "row " + std::to_string(s) + " does not have " + std::to_string(actions) + " entries";
    }
    for (Eigen::Index a = 0; a < actions; ++a) {
      const auto& v = row[static_cast<std::size_t>(a)];
      const auto& c = count_row[static_cast<std::size_t>(a)];
      if (!v.is_number() || !std::isfinite(v.get<double>()) || !c.is_number_integer() ||
          c.get<std::int64_t>() < 0 || c.get<std::int64_t>() > INT32_MAX) {
        return "entry (" + std::to_string(s) + ", " + std::to_string(a) +
               ") is not a finite "
               "value with a non-negative whole visit count";
      }
      q(s, a) = v.get<double>();
      visits(s, a) = static_cast<int>(c.get<std::int64_t>());
    }
  }
  return std::nullopt;
}

namespace {

/// The grid's edges and angles in the edge units, as q_document_to_json writes them.
struct GridJson {
  json state_edges_cm = json::array();
  json velocity_edges_cm_s;  // null without velocity
  json action_angles_deg = json::array();
};

GridJson grid_json(const LearningSpace& space) {
  GridJson g;
  const Grid1D& position = space.grid().dim(0);
  for (int i = 0; i <= position.levels(); ++i) {
    g.state_edges_cm.push_back(position.edge(i) * kCmPerM);
  }
  if (space.uses_velocity()) {
    g.velocity_edges_cm_s = json::array();
    const Grid1D& velocity = space.grid().dim(1);
    for (int i = 0; i <= velocity.levels(); ++i) {
      g.velocity_edges_cm_s.push_back(velocity.edge(i) * kCmPerM);
    }
  }
  for (int a = 0; a < space.actions(); ++a) {
    g.action_angles_deg.push_back(space.action_rad(a) * kDegPerRad);
  }
  return g;
}

/// The first place `got` differs from `want` (same length, each number within 1e-6 of it).
std::optional<std::string> array_mismatch(const json& got, const json& want, const char* field,
                                          const char* unit) {
  if (!got.is_array()) {
    return std::string(field) + ": expected an array of numbers";
  }
  if (got.size() != want.size()) {
    return std::string(field) + ": " + std::to_string(got.size()) +
           " entries; this daemon's grid has " + std::to_string(want.size());
  }
  for (std::size_t i = 0; i < got.size(); ++i) {
    if (!got[i].is_number() || std::abs(got[i].get<double>() - want[i].get<double>()) > 1e-6) {
      return std::string(field) + "[" + std::to_string(i) + "]: " + got[i].dump() +
             "; this daemon's is " + want[i].dump() + " " + unit +
             " (the table was learned on another grid)";
    }
  }
  return std::nullopt;
}

}  // namespace

json q_document_to_json(const LearningSpace& space, const LearningParams& learn,
                        const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
  json out = q_table_to_json(q, visits);
  GridJson grid = grid_json(space);
  out["state_edges_cm"] = std::move(grid.state_edges_cm);
  out["action_angles_deg"] = std::move(grid.action_angles_deg);
  out["position_levels"] = learn.position_levels;
  out["velocity_levels"] = learn.velocity_levels;
  if (!grid.velocity_edges_cm_s.is_null()) {
    out["velocity_edges_cm_s"] = std::move(grid.velocity_edges_cm_s);
  }
  out["period_s"] = learn.period_s;
  return out;
}

std::optional<std::string> q_grid_mismatch(const json& j, const LearningSpace& space,
                                           const LearningParams& learn) {
  if (j.is_object() && j.contains("period_s")) {
    const json& period = j.at("period_s");
    if (!period.is_number() || std::abs(period.get<double>() - learn.period_s) > 1e-9) {
      return "period_s: the table was learned at " + period.dump() +
             " s; this daemon's period is " + json(learn.period_s).dump() + " s (learn.period_s)";
    }
  }
  const GridJson grid = grid_json(space);
  const std::array<std::tuple<const char*, const json*, const char*>, 3> fields{
      {{"state_edges_cm", &grid.state_edges_cm, "cm"},
       {"action_angles_deg", &grid.action_angles_deg, "deg"},
       {"velocity_edges_cm_s", &grid.velocity_edges_cm_s, "cm/s"}}};
  for (const auto& [field, want, unit] : fields) {
    if (!j.is_object() || !j.contains(field)) {
      continue;
    }
    if (want->is_null()) {
      return std::string(field) + ": this daemon's state has no velocity";
    }
    if (auto error = array_mismatch(j.at(field), *want, field, unit)) {
      return error;
    }
  }
  return std::nullopt;
}

json experiment_to_json(const ExperimentResult& result) {
  json trials = json::array();
  // ε only where it selects: greedy selection (the paper) has none to show.
  const bool uses_epsilon = result.config.learn.selection == Selection::kEpsilonGreedy;
  for (const auto& trial : result.trials) {
    trials.push_back({{"trial", trial.index + 1},
                      {"start_cm", trial.start_m * kCmPerM},
                      {"iterations", trial.iterations},
                      {"ended", kTrialEndNames[static_cast<std::size_t>(trial.ended)]},
                      {"return", trial.trial_return},
                      {"epsilon", uses_epsilon ? json(trial.epsilon) : json(nullptr)}});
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
    entry["ball_band"] = metrics_to_json(e.ball_band);
    evaluation[e.name] = entry;
  }
  // The document PUT /q takes, with the model sweeps that shaped it.
  json q_table =
      q_document_to_json(LearningSpace(result.config.learn, result.config.plant.beam_length_m),
                         result.config.learn, result.q, result.visits);
  q_table["model_sweeps"] = result.model_sweeps;
  return json{
      {"format", "qbeam-experiment-1"},
      {"seed", result.config.run.seed},
      {"config", config_to_json(result.config)},
      {"trials", trials},
      {"settled_trials", result.settled_trials},
      {"rounds", rounds_to_json(result)},
      {"q", q_table},
      {"policy", {{"action", policy_action}, {"angle_deg", policy_angle}}},
      {"network",
       {{"fit_rmse_deg", result.fit.rmse * kDegPerRad},
        {"fit_max_error_deg", result.fit.max_abs_error * kDegPerRad},
        {"fit_iterations", result.fit.iterations},
        {"refine", refine_to_json(result.refine)},
        {"curve", {{"position_cm", curve_x}, {"angle_deg", curve_angle}}},
        {"weights", network_to_json(result.network)}}},
      {"evaluation", evaluation},
  };
}

}  // namespace qbeam::api
