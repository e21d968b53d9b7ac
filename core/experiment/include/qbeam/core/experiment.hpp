#pragma once
/// @file The offline experiment: the paper's Table 2 end to end on the simulated rig, faster than
/// real time, and the Table 3 comparison with the PID and LQR baselines.

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/mlp.hpp"
#include "qbeam/core/network_fit.hpp"
#include "qbeam/core/network_refine.hpp"
#include "qbeam/core/pid_controller.hpp"
#include "qbeam/core/policy.hpp"
#include "qbeam/core/step_metrics.hpp"
#include "qbeam/core/trial_learner.hpp"

namespace qbeam {

struct TrajectoryPoint {
  double time_s = 0.0;        ///< from the start of the run
  double position_m = 0.0;    ///< measured
  double velocity_m_s = 0.0;  ///< estimated
  double angle_rad = 0.0;     ///< commanded for the coming period
  int state = -1;             ///< learning state of the observation
};

struct TrialRecord {
  int index = 0;
  double start_m = 0.0;
  int iterations = 0;
  TrialEnd ended = TrialEnd::kRunning;
  double trial_return = 0.0;
  double epsilon = 0.0;
  std::vector<TrajectoryPoint> trajectory;  ///< the paper's Fig. 5
};

struct ControllerEvaluation {
  std::string name;               ///< tabular, network, pid, lqr
  double start_m = 0.0;           ///< where the ball rested at the start
  bool reached_end_stop = false;  ///< the ball touched 0 or the beam's length
  StepMetrics goal_band;          ///< band = the goal state (the paper's Table 3)
  StepMetrics tight_band;         ///< band = setpoint ± eval.band_percent of the beam
  /// The tight band judged on where the simulated ball really was, not on its noisy readings:
  /// a peak of the sensor's noise is no overshoot of the ball.
  StepMetrics ball_band;
  std::vector<TrajectoryPoint> response;  ///< the paper's Fig. 9
};

/// The gate a learned controller must pass before it drives (the daemon's serve.gate, and
/// learn.until=gate): settled and held in the goal state from every start of sweep_starts_m(),
/// never at an end stop.
struct GateResult {
  bool passed = false;
  int starts = 0;
  int settled = 0;
  int end_stops = 0;  ///< runs in which the ball reached an end stop
  std::vector<double> failed_starts_m;
};

/// How learning went: one round of learn.trials trials with learn.until=trials; with gate, rounds
/// until a learned controller passed, a fresh Q every learn.restart_rounds rounds.
struct LearningRounds {
  int rounds = 0;       ///< rounds run, restarts included
  int restarts = 0;     ///< fresh Q tables after the first
  int trials = 0;       ///< trials over every round
  int trials_of_q = 0;  ///< trials that learned the final Q (since the last restart)
  /// Plant time spent in learning trials over every round, dropped Q tables included (their
  /// iterations × learn.period_s): how long a rig, or the simulation at real time, learns.
  double plant_s = 0.0;
  std::string passed_by;  ///< "tabular" or "network" (tabular first); empty when neither passed
  GateResult tabular;     ///< the last round's gate
  GateResult network;
};

struct ExperimentResult {
  ExperimentConfig config;
  std::vector<double> action_angles_rad;
  std::vector<double> state_edges_m;  ///< position edges
  double goal_lo_m = 0.0;             ///< the goal state's position band
  double goal_hi_m = 0.0;
  std::vector<TrialRecord> trials;  ///< every round's, in order (indices number on within a Q)
  int settled_trials = 0;
  LearningRounds rounds;
  Eigen::MatrixXd q;  ///< rows = states (the paper's Fig. 6)
  Eigen::MatrixXi visits;
  int model_sweeps = 0;
  TabularPolicy policy;  ///< Fig. 7
  Mlp network;
  FitReport fit;
  RefineReport refine;  ///< the learning trials that refined the fitted network, if any
  /// (position m, angle rad) at v = 0 as the network controller commands it (clipped), Fig. 8.
  std::vector<std::array<double, 2>> network_curve;
  std::vector<ControllerEvaluation> evaluations;
};

/// Learns, extracts the policy, fits the network and evaluates all controllers. Deterministic for
/// config.run.seed. The config must have passed validate().
ExperimentResult run_experiment(const ExperimentConfig& config);

/// Table 2, step 6: fits the policy network to (state centre → policy angle) for every state
/// visited at least net.min_visits times; `report` gets the fit error.
Mlp fit_policy_network(const ExperimentConfig& config, const LearningSpace& space,
                       const TabularPolicy& policy, const Eigen::MatrixXi& visits,
                       FitReport& report);

struct PolicyNetwork {
  Mlp network;
  FitReport fit;
  RefineReport refine;
};

/// fit_policy_network, then (net.refine_generations > 0) refine_network on the configured plant:
/// what `qbeamd experiment` and the daemon's end of learning both run, on the same streams.
PolicyNetwork learn_policy_network(const ExperimentConfig& config, const LearningSpace& space,
                                   const TabularPolicy& policy, const Eigen::MatrixXi& visits,
                                   const std::function<bool()>& cancelled = {});

/// The baselines of `config`, designed from its plant, sensor and period (docs/MODEL.md, eqs.
/// M6-M7), aimed at learn.setpoint_cm within the angle limit.
PidController make_pid(const ExperimentConfig& config);
LqrController make_lqr(const ExperimentConfig& config);

/// One closed-loop run of `controller` on a fresh rig from eval.start_cm, with the evaluation's
/// noise stream, so every controller faces the same start and the same noise.
ControllerEvaluation evaluate_controller(const ExperimentConfig& config, const LearningSpace& space,
                                         Controller& controller, std::string name);
/// The same from `start_m`.
ControllerEvaluation evaluate_controller(const ExperimentConfig& config, const LearningSpace& space,
                                         Controller& controller, std::string name, double start_m);

/// The gate's test of one learned controller (`name`: tabular or network), on config's plant.
GateResult gate_test(const ExperimentConfig& config, const LearningSpace& space,
                     Controller& controller, const std::string& name);

/// The run.seed the `restart`-th fresh Q of learn.until=gate learns with (1, 2, …): derived from
/// config.run.seed, so a seed reproduces every restart.
std::int64_t restart_seed(const ExperimentConfig& config, int restart);

/// The starts every controller is tested from ("multiple tests", as the paper did): 2, 5, 10,
/// 30, 35 and 38 cm on a 40 cm beam, scaled to others.
std::vector<double> standard_starts_m(double beam_length_m);

}  // namespace qbeam
