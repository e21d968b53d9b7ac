#include "qbeam/core/sweep.hpp"

#include <algorithm>
#include <cmath>

#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/pid_controller.hpp"

namespace qbeam {
namespace {

constexpr double kSameStartM = 1e-9;

std::vector<SweepRun> runs_of_seed(const ExperimentConfig& base, std::int64_t seed,
                                   const std::vector<double>& starts) {
  ExperimentConfig config = base;
  config.run.seed = seed;
  const ExperimentResult result = run_experiment(config);
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  TabularController tabular(space, result.policy);
  NetworkController network = make_network_controller(config, result.network);
  PidController pid = make_pid(config);
  LqrController lqr = make_lqr(config);
  const std::array<std::pair<const char*, Controller*>, 4> controllers{
      {{"tabular", &tabular}, {"network", &network}, {"pid", &pid}, {"lqr", &lqr}}};
  std::vector<SweepRun> rows;
  for (const auto& [name, controller] : controllers) {
    for (const double start : starts) {
      ControllerEvaluation e = evaluate_controller(config, space, *controller, name, start);
      SweepRun row;
      row.seed = seed;
      row.settled_trials = result.settled_trials;
      row.trials = static_cast<int>(result.trials.size());
      row.rounds = result.rounds.rounds;
      row.restarts = result.rounds.restarts;
      row.rounds_trials = result.rounds.trials;
      row.learning_plant_s = result.rounds.plant_s;
      row.passed_by = result.rounds.passed_by;
      row.controller = name;
      row.start_m = start;
      row.reached_end_stop = e.reached_end_stop;
      row.goal_band = e.goal_band;
      row.tight_band = e.tight_band;
      row.ball_band = e.ball_band;
      rows.push_back(std::move(row));
    }
  }
  return rows;
}

}  // namespace

std::vector<double> sweep_starts_m(const ExperimentConfig& config) {
  std::vector<double> starts{config.eval.start_m};
  for (const double s : standard_starts_m(config.plant.beam_length_m)) {
    if (std::abs(s - config.eval.start_m) > kSameStartM) {
      starts.push_back(s);
    }
  }
  return starts;
}

std::vector<SweepRun> sweep_seed(const ExperimentConfig& config, std::int64_t seed) {
  return runs_of_seed(config, seed, sweep_starts_m(config));
}

Spread spread_of(std::vector<double> values) {
  Spread s;
  s.count = static_cast<int>(values.size());
  if (values.empty()) {
    return s;
  }
  std::sort(values.begin(), values.end());
  const std::size_t n = values.size();
  s.median = n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
  s.min = values.front();
  s.max = values.back();
  return s;
}

const StepMetrics& judged(const SweepRun& run, SweepBand band) {
  switch (band) {
    case SweepBand::kGoal:
      return run.goal_band;
    case SweepBand::kTight:
      return run.tight_band;
    case SweepBand::kBall:
      return run.ball_band;
    case SweepBand::kWideTabular:
      return run.controller == "tabular" ? run.goal_band : run.tight_band;
  }
  return run.goal_band;
}

SweepSummary summarize_sweep(const std::vector<SweepRun>& runs, double reference_start_m,
                             double setpoint_m, SweepBand band) {
  SweepSummary summary;
  summary.band = band;
  summary.reference_start_m = reference_start_m;
  summary.setpoint_m = setpoint_m;
  const auto is_reference = [&](const SweepRun& r) {
    return std::abs(r.start_m - reference_start_m) <= kSameStartM;
  };
  std::vector<double> settled_trials;
  std::vector<double> rounds;
  std::vector<double> rounds_trials;
  std::vector<double> trials_of_q;
  std::vector<double> learning_plant_s;
  for (const auto& r : runs) {
    if (r.controller == "tabular" && is_reference(r)) {
      settled_trials.push_back(r.settled_trials);
      summary.trials_per_seed = r.trials;
      rounds.push_back(r.rounds);
      rounds_trials.push_back(r.rounds_trials);
      trials_of_q.push_back(r.trials);
      learning_plant_s.push_back(r.learning_plant_s);
      summary.gate_passed += r.passed_by.empty() ? 0 : 1;
      summary.restarts += r.restarts;
    }
  }
  summary.rounds = spread_of(rounds);
  summary.rounds_trials = spread_of(rounds_trials);
  summary.trials_of_q = spread_of(trials_of_q);
  summary.learning_plant_s = spread_of(learning_plant_s);
  summary.seeds = static_cast<int>(settled_trials.size());
  summary.settled_trials = spread_of(settled_trials);

  for (const char* name : {"tabular", "network", "pid", "lqr"}) {
    ControllerSummary c;
    c.controller = name;
    std::vector<double> iterations;
    std::vector<double> times;
    std::vector<double> positions;
    std::vector<double> oscillations;
    for (const auto& r : runs) {
      if (r.controller != name) {
        continue;
      }
      const StepMetrics& m = judged(r, band);
      ++c.all_starts_runs;
      c.all_starts_settled += m.settled ? 1 : 0;
      c.end_stop_runs += r.reached_end_stop ? 1 : 0;
      if (!is_reference(r)) {
        continue;
      }
      ++c.runs;
      c.ends_in_band += m.ends_in_band ? 1 : 0;
      positions.push_back(m.settled_position_m);
      if (m.settled) {
        ++c.settled;
        iterations.push_back(m.settle_index);
        times.push_back(m.settling_time_s);
        oscillations.push_back(m.oscillation_pp_m);
      }
    }
    c.settle_iterations = spread_of(iterations);
    c.settling_time_s = spread_of(times);
    c.settled_position_m = spread_of(positions);
    c.oscillation_pp_m = spread_of(oscillations);
    summary.controllers.push_back(std::move(c));
  }

  // Seed by seed, network against tabular from the reference start.
  for (const auto& t : runs) {
    if (t.controller != "tabular" || !is_reference(t)) {
      continue;
    }
    const auto n = std::find_if(runs.begin(), runs.end(), [&](const SweepRun& r) {
      return r.seed == t.seed && r.controller == "network" && is_reference(r);
    });
    if (n == runs.end()) {
      continue;
    }
    const StepMetrics& mt = judged(t, band);
    const StepMetrics& mn = judged(*n, band);
    summary.network_closer +=
        std::abs(mn.settled_position_m - setpoint_m) < std::abs(mt.settled_position_m - setpoint_m)
            ? 1
            : 0;
    if (mt.settled && mn.settled) {
      ++summary.both_settled;
      summary.network_smaller_osc += mn.oscillation_pp_m < mt.oscillation_pp_m ? 1 : 0;
      summary.network_later += mn.settle_index > mt.settle_index ? 1 : 0;
    }
  }
  return summary;
}

}  // namespace qbeam
