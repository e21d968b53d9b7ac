#include "qbeam/core/experiment.hpp"

#include <array>
#include <optional>

#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/network_refine.hpp"
#include "qbeam/core/random.hpp"
#include "qbeam/core/simulated_rig.hpp"
#include "qbeam/core/sweep.hpp"

namespace qbeam {
namespace {

// Independent random streams of one experiment seed.
enum Stream : std::uint64_t { kStarts = 1, kAgent, kLearnNoise, kEvalNoise, kNetInit, kNetRefine };

std::uint64_t stream_seed(const ExperimentConfig& config, Stream stream) {
  return derive_seed(static_cast<std::uint64_t>(config.run.seed), stream);
}

/// The learning trials of one Q: the rig, the estimator, the learner and the starts' stream
/// carry on from one round of trials to the next, as from one trial to the next.
class TrialRunner {
 public:
  TrialRunner(const ExperimentConfig& config, const LearningSpace& space, QAgent& agent)
      : config_(config),
        space_(space),
        agent_(agent),
        rig_(config.plant, config.sensor, stream_seed(config, kLearnNoise)),
        estimator_(config.estimator),
        learner_(space, agent, config.learn),
        starts_(stream_seed(config, kStarts)) {}

  /// Trials from now on end after this many iterations (learn.later_max_iterations).
  void limit_iterations(int max_iterations) {
    learner_.set_limits(max_iterations, learner_.settle_iterations());
  }

  /// `count` more trials, numbered on from the last; appended to `trials`. Returns the plant time
  /// they took (their iterations × learn.period_s).
  double run(int count, std::vector<TrialRecord>& trials, int& model_sweeps) {
    const auto& learn = config_.learn;
    double plant_s = 0.0;
    for (int n = 0; n < count; ++n, ++next_) {
      TrialRecord record;
      record.index = next_;
      // Table 2, step 4.i: leave the ball randomly on the beam.
      record.start_m = starts_.uniform(learn.start_min_m, learn.start_max_m);
      rig_.place_ball(record.start_m);
      estimator_.reset();
      learner_.begin_trial(next_);
      record.epsilon = learner_.epsilon();
      const double t0 = rig_.time_s();
      while (true) {
        const Observation obs = estimator_.update(rig_.measure());
        const double angle = learner_.step(obs);
        record.trajectory.push_back(TrajectoryPoint{obs.time_s - t0, obs.position_m,
                                                    obs.velocity_m_s, angle, space_.state_of(obs)});
        if (learner_.ended() != TrialEnd::kRunning) {
          break;
        }
        rig_.advance(learn.period_s, angle);
      }
      record.iterations = learner_.iterations();
      record.ended = learner_.ended();
      record.trial_return = learner_.trial_return();
      plant_s += record.iterations * learn.period_s;
      trials.push_back(std::move(record));
      if (learn.model == ModelUse::kSeed) {
        model_sweeps += agent_.model_value_iteration(learn.model_sweeps, learn.model_tolerance);
      }
    }
    if (learn.model == ModelUse::kRefine) {
      model_sweeps += agent_.model_value_iteration(learn.model_sweeps, learn.model_tolerance);
    }
    return plant_s;
  }

 private:
  const ExperimentConfig& config_;
  const LearningSpace& space_;
  QAgent& agent_;
  SimulatedRig rig_;
  StateEstimator estimator_;
  TrialLearner learner_;
  Rng starts_;
  int next_ = 0;
};

}  // namespace

Mlp fit_policy_network(const ExperimentConfig& config, const LearningSpace& space,
                       const TabularPolicy& policy, const Eigen::MatrixXi& visits,
                       FitReport& report) {
  // Table 2, step 6: (state → policy angle) for every state visited often enough, at its centre
  // or at samples_per_state points per dimension spread evenly inside it.
  const int dims = space.grid().dims();
  std::vector<int> visited;
  for (int s = 0; s < space.states(); ++s) {
    if (policy.action[static_cast<std::size_t>(s)] >= 0 &&
        visits.row(s).sum() >= config.net.min_visits) {
      visited.push_back(s);
    }
  }
  const int k = config.net.samples_per_state;
  int per_state = 1;
  for (int d = 0; d < dims; ++d) {
    per_state *= k;
  }
  const auto rows = static_cast<Eigen::Index>(visited.size()) * per_state;
  Eigen::MatrixXd inputs(rows, dims);
  Eigen::VectorXd targets(rows);
  Eigen::Index row = 0;
  for (const int state : visited) {
    for (int sample = 0; sample < per_state; ++sample, ++row) {
      int rest = sample;
      for (int d = 0; d < dims; ++d) {
        const Grid1D& grid = space.grid().dim(d);
        const int level = space.grid().level(state, d);
        inputs(row, d) =
            k == 1 ? grid.centre(level) : grid.edge(level) + (rest % k + 0.5) * grid.width() / k;
        rest /= k;
      }
      targets(row) = policy.angle_rad[static_cast<std::size_t>(state)];
    }
  }
  Mlp network(dims, config.net.hidden_units);
  for (int d = 0; d < dims; ++d) {
    network.set_input_range(d, space.grid().dim(d).lo(), space.grid().dim(d).hi());
  }
  network.set_output_range(-config.learn.action_limit_rad, config.learn.action_limit_rad);
  report = FitReport{};
  if (!visited.empty()) {
    report = fit_network(network, inputs, targets, config.net, stream_seed(config, kNetInit));
  }
  return network;
}

PolicyNetwork learn_policy_network(const ExperimentConfig& config, const LearningSpace& space,
                                   const TabularPolicy& policy, const Eigen::MatrixXi& visits,
                                   const std::function<bool()>& cancelled) {
  PolicyNetwork learned;
  learned.network = with_controller_inputs(
      config, fit_policy_network(config, space, policy, visits, learned.fit));
  if (learned.fit.iterations > 0) {
    learned.refine =
        refine_network(config, space, learned.network, stream_seed(config, kNetRefine), cancelled);
  }
  return learned;
}

ControllerEvaluation evaluate_controller(const ExperimentConfig& config, const LearningSpace& space,
                                         Controller& controller, std::string name) {
  return evaluate_controller(config, space, controller, std::move(name), config.eval.start_m);
}

std::vector<double> standard_starts_m(double beam_length_m) {
  // 2, 5, 10, 30, 35 and 38 cm on the paper's 40 cm beam: both ends and both sides of the goal.
  constexpr std::array<double, 6> kFractions{0.05, 0.125, 0.25, 0.75, 0.875, 0.95};
  std::vector<double> starts;
  starts.reserve(kFractions.size());
  for (const double f : kFractions) {
    starts.push_back(f * beam_length_m);
  }
  return starts;
}

PidController make_pid(const ExperimentConfig& config) {
  return {config.pid,
          config.plant,
          config.sensor,
          config.learn.period_s,
          config.learn.setpoint_m,
          config.plant.angle_limit_rad};
}

LqrController make_lqr(const ExperimentConfig& config) {
  return {config.lqr,
          config.plant,
          config.sensor,
          config.learn.period_s,
          config.learn.setpoint_m,
          config.plant.angle_limit_rad};
}

ControllerEvaluation evaluate_controller(const ExperimentConfig& config, const LearningSpace& space,
                                         Controller& controller, std::string name, double start_m) {
  SimulatedRig rig(config.plant, config.sensor, stream_seed(config, kEvalNoise));
  StateEstimator estimator(config.estimator);
  rig.place_ball(start_m);
  controller.reset();
  const double period = config.learn.period_s;
  ControllerEvaluation evaluation;
  evaluation.name = std::move(name);
  evaluation.start_m = start_m;
  const double length = config.plant.beam_length_m;
  evaluation.response.reserve(static_cast<std::size_t>(config.eval.iterations));
  std::vector<double> time;
  std::vector<double> position;
  std::vector<double> ball_position;
  for (int i = 0; i < config.eval.iterations; ++i) {
    const Observation obs = estimator.update(rig.measure());
    const double angle = controller.update(obs, period);
    evaluation.response.push_back(
        TrajectoryPoint{obs.time_s, obs.position_m, obs.velocity_m_s, angle, space.state_of(obs)});
    time.push_back(obs.time_s);
    position.push_back(obs.position_m);
    const double x = rig.model().state().position_m;
    ball_position.push_back(x);
    evaluation.reached_end_stop = evaluation.reached_end_stop || x <= 0.0 || x >= length;
    rig.advance(period, angle);
  }
  const double setpoint = config.learn.setpoint_m;
  const double half_band = config.eval.band_fraction * config.plant.beam_length_m;
  // Settled = held in the band for the periods that end a learning trial.
  const int hold = config.learn.settle_iterations;
  evaluation.goal_band =
      step_metrics(time, position, start_m, setpoint, Band{space.goal_lo_m(), space.goal_hi_m()},
                   hold, config.eval.settle_window_s);
  const Band tight{setpoint - half_band, setpoint + half_band};
  evaluation.tight_band =
      step_metrics(time, position, start_m, setpoint, tight, hold, config.eval.settle_window_s);
  evaluation.ball_band = step_metrics(time, ball_position, start_m, setpoint, tight, hold,
                                      config.eval.settle_window_s);
  return evaluation;
}

GateResult gate_test(const ExperimentConfig& config, const LearningSpace& space,
                     Controller& controller, const std::string& name) {
  GateResult g;
  for (const double start : sweep_starts_m(config)) {
    const ControllerEvaluation e = evaluate_controller(config, space, controller, name, start);
    ++g.starts;
    g.settled += e.goal_band.settled ? 1 : 0;
    g.end_stops += e.reached_end_stop ? 1 : 0;
    if (!e.goal_band.settled || e.reached_end_stop) {
      g.failed_starts_m.push_back(start);
    }
  }
  g.passed = g.failed_starts_m.empty();
  return g;
}

std::int64_t restart_seed(const ExperimentConfig& config, int restart) {
  return static_cast<std::int64_t>(derive_run_seed(static_cast<std::uint64_t>(config.run.seed),
                                                   7000 + static_cast<std::uint64_t>(restart)));
}

ExperimentResult run_experiment(const ExperimentConfig& config) {
  ExperimentResult result;
  result.config = config;
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  result.action_angles_rad = space.action_angles_rad();
  result.goal_lo_m = space.goal_lo_m();
  result.goal_hi_m = space.goal_hi_m();
  for (int i = 0; i <= space.grid().dim(0).levels(); ++i) {
    result.state_edges_m.push_back(space.grid().dim(0).edge(i));
  }

  // learn.until=trials: one round of learn.trials trials (Table 2, "Until Trials exhaust").
  // learn.until=gate: rounds of them, Q carried over as between trials, until a learned
  // controller passes the gate ("After enough trials, the Q matrix is obtained", section 5); every
  // learn.restart_rounds rounds a fresh Q with a seed derived from run.seed. The gate judges on
  // `config`'s evaluation stream, the same for every round.
  const bool until_gate = config.learn.until == LearnUntil::kGate;
  ExperimentConfig learning = config;
  std::optional<QAgent> agent;
  std::optional<TrialRunner> runner;
  PolicyNetwork learned;
  LearningRounds& rounds = result.rounds;
  for (int round = 1;; ++round) {
    if (round == 1 || (round - 1) % config.learn.restart_rounds == 0) {
      if (round > 1) {
        ++rounds.restarts;
        learning.run.seed = restart_seed(config, rounds.restarts);
        result.trials.clear();  // the trials of the Q that is dropped
        result.model_sweeps = 0;
        rounds.trials_of_q = 0;
      }
      runner.reset();
      agent.emplace(space.states(), space.actions(), learning.learn, stream_seed(learning, kAgent));
      runner.emplace(learning, space, *agent);
    }
    if (round > 1) {
      runner->limit_iterations(later_max_iterations(config.learn, config.learn.max_iterations));
    }
    rounds.plant_s += runner->run(config.learn.trials, result.trials, result.model_sweeps);
    rounds.rounds = round;
    rounds.trials += config.learn.trials;
    rounds.trials_of_q += config.learn.trials;
    result.policy = extract_policy(space, *agent);  // eq. (9)
    learned = learn_policy_network(learning, space, result.policy, agent->visits());
    if (!until_gate) {
      break;  // the paper's protocol, unchanged: no gate in it
    }
    TabularController tabular(space, result.policy);
    NetworkController network = make_network_controller(config, learned.network);
    rounds.tabular = gate_test(config, space, tabular, "tabular");
    rounds.network = gate_test(config, space, network, "network");
    rounds.passed_by = rounds.tabular.passed ? "tabular" : rounds.network.passed ? "network" : "";
    if (!rounds.passed_by.empty() || round >= config.learn.max_rounds) {
      break;
    }
  }
  for (const auto& trial : result.trials) {
    result.settled_trials += trial.ended == TrialEnd::kSettled ? 1 : 0;
  }
  result.q = agent->q();
  result.visits = agent->visits();
  result.network = std::move(learned.network);
  result.fit = learned.fit;
  result.refine = learned.refine;
  // Fig. 8: what the network controller commands over the beam (at zero velocity).
  {
    NetworkController controller(result.network, config.learn.action_limit_rad);
    constexpr int kCurvePoints = 81;
    const double length = config.plant.beam_length_m;
    for (int i = 0; i < kCurvePoints; ++i) {
      const double x = length * i / (kCurvePoints - 1);
      result.network_curve.push_back({x, controller.update(Observation{0.0, x, 0.0}, 0.0)});
    }
  }

  TabularController tabular(space, result.policy);
  NetworkController network = make_network_controller(config, result.network);
  PidController pid = make_pid(config);
  LqrController lqr = make_lqr(config);
  result.evaluations.push_back(evaluate_controller(config, space, tabular, "tabular"));
  result.evaluations.push_back(evaluate_controller(config, space, network, "network"));
  result.evaluations.push_back(evaluate_controller(config, space, pid, "pid"));
  result.evaluations.push_back(evaluate_controller(config, space, lqr, "lqr"));
  return result;
}

}  // namespace qbeam
