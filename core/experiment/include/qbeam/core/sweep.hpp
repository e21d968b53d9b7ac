#pragma once
/// @file Many seeds of one experiment, every controller from several starts ("multiple tests",
/// as the paper did), and the distribution of the paper's Table 3 figures over them.

#include <cstdint>
#include <string>
#include <vector>

#include "qbeam/core/experiment.hpp"

namespace qbeam {

/// Which band each controller is judged in.
enum class SweepBand {
  kGoal,   ///< every controller in the goal state (the paper's Table 3 band), the default
  kTight,  ///< every controller in setpoint ± eval.band_percent
  kBall,   ///< the tight band, judged on the simulated ball's true position (no sensor noise)
  /// The paper's "wider settling zone for the normal Q-learning controller": tabular in the goal
  /// state, the others in the tight band.
  kWideTabular,
};

/// One controller's run from one start on one seed, judged in both bands.
struct SweepRun {
  std::int64_t seed = 0;
  int settled_trials = 0;  ///< learning trials of this seed that ended settled
  int trials = 0;
  /// learn.until=gate: rounds run, fresh Q tables, trials over every round, and which learned
  /// controller passed the gate at the end ("" when none did).
  int rounds = 1;
  int restarts = 0;
  int rounds_trials = 0;
  double learning_plant_s = 0.0;  ///< LearningRounds::plant_s
  std::string passed_by;
  std::string controller;  ///< tabular, network, pid, lqr
  double start_m = 0.0;
  bool reached_end_stop = false;
  StepMetrics goal_band;
  StepMetrics tight_band;
  StepMetrics ball_band;  ///< the tight band on the ball's true position
};

/// The starts a sweep runs every controller from: eval.start_cm first, then the standard
/// starts not equal to it.
std::vector<double> sweep_starts_m(const ExperimentConfig& config);

/// Learns with run.seed = `seed` and evaluates tabular, network, PID and LQR from every start of
/// sweep_starts_m(): rows by controller, then start. Deterministic for (config, seed); the
/// parallel runner is the caller's (core has no threads).
std::vector<SweepRun> sweep_seed(const ExperimentConfig& config, std::int64_t seed);

/// Median and range of a set of values (empty: count 0).
struct Spread {
  int count = 0;
  double median = 0.0;
  double min = 0.0;
  double max = 0.0;
};
Spread spread_of(std::vector<double> values);

/// One controller's row of the distribution table, from the reference start.
struct ControllerSummary {
  std::string controller;
  int runs = 0;                ///< seeds
  int settled = 0;             ///< settled and held from the reference start
  int ends_in_band = 0;        ///< in the band at the end, held or not
  Spread settle_iterations;    ///< of the settled runs
  Spread settling_time_s;      ///< of the settled runs
  Spread settled_position_m;   ///< of every run (mean of the held part, or of the final window)
  Spread oscillation_pp_m;     ///< of the settled runs
  int all_starts_runs = 0;     ///< seeds × starts
  int all_starts_settled = 0;  ///< settled from every start counted together
  int end_stop_runs = 0;       ///< runs (any start) in which the ball reached an end stop
};

struct SweepSummary {
  SweepBand band = SweepBand::kGoal;
  double reference_start_m = 0.0;
  double setpoint_m = 0.0;
  int seeds = 0;
  Spread settled_trials;  ///< per seed
  int trials_per_seed = 0;
  /// learn.until=gate: seeds whose learning ended with a learned controller passing the gate,
  /// the rounds and trials that took (of every seed), and the fresh Q tables over all seeds.
  bool until_gate = false;
  int gate_passed = 0;
  Spread rounds;
  Spread rounds_trials;
  Spread trials_of_q;       ///< trials that learned each seed's final Q
  Spread learning_plant_s;  ///< plant time learning took, every round's
  int restarts = 0;
  std::vector<ControllerSummary> controllers;
  /// Network against tabular from the reference start, seed by seed (the paper's claims).
  int network_closer = 0;       ///< |settled position − setpoint| smaller
  int network_smaller_osc = 0;  ///< of the seeds where both settled
  int network_later = 0;        ///< settles later, of the seeds where both settled
  int both_settled = 0;
};

/// The band a controller is judged in under `band`.
const StepMetrics& judged(const SweepRun& run, SweepBand band);

SweepSummary summarize_sweep(const std::vector<SweepRun>& runs, double reference_start_m,
                             double setpoint_m, SweepBand band);

}  // namespace qbeam
