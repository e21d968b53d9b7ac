#include "qbeam/core/experiment.hpp"

#include <array>

#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/network_refine.hpp"
#include "qbeam/core/random.hpp"
#include "qbeam/core/simulated_rig.hpp"

namespace qbeam {
namespace {

// Independent random streams of one experiment seed.
enum Stream : std::uint64_t { kStarts = 1, kAgent, kLearnNoise, kEvalNoise, kNetInit, kNetRefine };

std::uint64_t stream_seed(const ExperimentConfig& config, Stream stream) {
  return derive_seed(static_cast<std::uint64_t>(config.run.seed), stream);
}

std::vector<TrialRecord> run_trials(const ExperimentConfig& config, const LearningSpace& space,
                                    QAgent& agent, int& model_sweeps) {
  const auto& learn = config.learn;
  SimulatedRig rig(config.plant, config.sensor, stream_seed(config, kLearnNoise));
  StateEstimator estimator(config.estimator);
  TrialLearner learner(space, agent, learn);
  Rng starts(stream_seed(config, kStarts));
  std::vector<TrialRecord> trials;
  trials.reserve(static_cast<std::size_t>(learn.trials));
  for (int k = 0; k < learn.trials; ++k) {
    TrialRecord record;
    record.index = k;
    // Table 2, step 4.i: leave the ball randomly on the beam.
    record.start_m = starts.uniform(learn.start_min_m, learn.start_max_m);
    rig.place_ball(record.start_m);
    estimator.reset();
    learner.begin_trial(k);
    record.epsilon = learner.epsilon();
    const double t0 = rig.time_s();
    while (true) {
      const Observation obs = estimator.update(rig.measure());
      const double angle = learner.step(obs);
      record.trajectory.push_back(TrajectoryPoint{obs.time_s - t0, obs.position_m, obs.velocity_m_s,
                                                  angle, space.state_of(obs)});
      if (learner.ended() != TrialEnd::kRunning) {
        break;
      }
      rig.advance(learn.period_s, angle);
    }
    record.iterations = learner.iterations();
    record.ended = learner.ended();
    record.trial_return = learner.trial_return();
    trials.push_back(std::move(record));
    if (learn.model == ModelUse::kSeed) {
      model_sweeps += agent.model_value_iteration(learn.model_sweeps, learn.model_tolerance);
    }
  }
  if (learn.model == ModelUse::kRefine) {
    model_sweeps += agent.model_value_iteration(learn.model_sweeps, learn.model_tolerance);
  }
  return trials;
}

}  // namespace

Mlp fit_policy_network(const ExperimentConfig& config, const LearningSpace& space,
                       const TabularPolicy& policy, const Eigen::MatrixXi& visits,
                       FitReport& report) {
  // Table 2, step 6: (state centre → policy angle) for every state visited often enough.
  const int dims = space.grid().dims();
  std::vector<int> visited;
  for (int s = 0; s < space.states(); ++s) {
    if (policy.action[static_cast<std::size_t>(s)] >= 0 &&
        visits.row(s).sum() >= config.net.min_visits) {
      visited.push_back(s);
    }
  }
  Eigen::MatrixXd inputs(static_cast<Eigen::Index>(visited.size()), dims);
  Eigen::VectorXd targets(static_cast<Eigen::Index>(visited.size()));
  for (std::size_t k = 0; k < visited.size(); ++k) {
    const auto row = static_cast<Eigen::Index>(k);
    for (int d = 0; d < dims; ++d) {
      inputs(row, d) = space.grid().centre(visited[k], d);
    }
    targets(row) = policy.angle_rad[static_cast<std::size_t>(visited[k])];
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

  QAgent agent(space.states(), space.actions(), config.learn, stream_seed(config, kAgent));
  result.trials = run_trials(config, space, agent, result.model_sweeps);
  for (const auto& trial : result.trials) {
    result.settled_trials += trial.ended == TrialEnd::kSettled ? 1 : 0;
  }
  result.q = agent.q();
  result.visits = agent.visits();
  result.policy = extract_policy(space, agent);  // eq. (9)
  PolicyNetwork learned = learn_policy_network(config, space, result.policy, result.visits);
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
