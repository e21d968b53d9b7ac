#include "qbeam/core/network_refine.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/random.hpp"
#include "qbeam/core/simulated_rig.hpp"
#include "qbeam/core/trial_learner.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam {
namespace {

struct Episode {
  double start_m;
  std::uint64_t noise_seed;
};

std::vector<Episode> draw_episodes(const LearningParams& learn, Rng& rng, int count) {
  // Stratified: the k-th start is uniform in the k-th of `count` equal slices of the range, so
  // every set covers the whole beam.
  std::vector<Episode> episodes(static_cast<std::size_t>(count));
  const double width = (learn.start_max_m - learn.start_min_m) / count;
  for (int k = 0; k < count; ++k) {
    auto& e = episodes[static_cast<std::size_t>(k)];
    e.start_m = learn.start_min_m + (k + rng.uniform01()) * width;
    e.noise_seed = rng.next_u64();
  }
  return episodes;
}

/// Mean return of `controller` over `episodes`: the learning reward summed over each trial.
double mean_return(const ExperimentConfig& config, const LearningSpace& space,
                   NetworkController& controller, const std::vector<Episode>& episodes,
                   int periods) {
  double total = 0.0;
  for (const Episode& e : episodes) {
    SimulatedRig rig(config.plant, config.sensor, e.noise_seed);
    StateEstimator estimator(config.estimator);
    controller.reset();
    rig.place_ball(e.start_m);
    double previous = 0.0;
    const double setpoint = config.learn.setpoint_m;
    const double direction = setpoint >= e.start_m ? 1.0 : -1.0;
    double beyond_m = 0.0;
    double late_sum_m = 0.0;
    const int late_from = periods / 2;
    for (int i = 0; i < periods; ++i) {
      const Observation obs = estimator.update(rig.measure());
      const double angle = controller.update(obs, config.learn.period_s);
      total += space.reward(obs, angle, previous);
      // The overshoot is judged on the simulated ball, not on the readings: a peak of the
      // sensor's noise would hide how far the ball went.
      const double ball_m = rig.model().state().position_m;
      beyond_m = std::max(beyond_m, direction * (ball_m - setpoint));
      if (i >= late_from) {
        late_sum_m += ball_m - setpoint;
      }
      previous = angle;
      rig.advance(config.learn.period_s, angle);
    }
    total -= config.net.refine_overshoot_per_cm * beyond_m * kCmPerM;
    // The steady-state error, on the ball too: a ball held short by the rail's friction costs as
    // the evaluation counts it, not only by the reward of its last periods.
    const double late_error_m = late_sum_m / static_cast<double>(periods - late_from);
    total -= config.net.refine_final_error_per_cm * std::abs(late_error_m) * kCmPerM;
  }
  return total / static_cast<double>(episodes.size());
}

}  // namespace

int refinement_trials(const NetworkParams& params) {
  return std::max(params.refine_generations, 0) * 2 * params.refine_pairs * params.refine_starts;
}

RefineReport refine_network(const ExperimentConfig& config, const LearningSpace& space, Mlp& net,
                            std::uint64_t seed, const std::function<bool()>& cancelled) {
  const NetworkParams& p = config.net;
  RefineReport report;
  if (p.refine_generations <= 0) {
    return report;
  }
  Rng rng(seed);
  const int periods =
      std::max(1, static_cast<int>(std::lround(p.refine_episode_s / config.learn.period_s)));
  const std::vector<Episode> validation = draw_episodes(config.learn, rng, p.refine_validation);
  // One controller for every candidate: the weights change, the observer's gain does not.
  NetworkController controller = make_network_controller(config, net);
  report.validation_return_before = mean_return(config, space, controller, validation, periods);

  Eigen::VectorXd mean = net.parameters();
  const auto n = mean.size();
  Eigen::VectorXd m = Eigen::VectorXd::Zero(n);
  Eigen::VectorXd v = Eigen::VectorXd::Zero(n);
  const int pairs = p.refine_pairs;
  std::vector<Eigen::VectorXd> noise(static_cast<std::size_t>(pairs), Eigen::VectorXd(n));
  std::vector<double> fitness(static_cast<std::size_t>(2 * pairs));
  std::vector<int> order(fitness.size());
  for (int g = 1; g <= p.refine_generations; ++g) {
    if (cancelled && cancelled()) {
      report.cancelled = true;
      return report;
    }
    const std::vector<Episode> episodes = draw_episodes(config.learn, rng, p.refine_starts);
    for (int k = 0; k < pairs; ++k) {
      auto& eps = noise[static_cast<std::size_t>(k)];
      for (Eigen::Index i = 0; i < n; ++i) {
        eps(i) = rng.normal();
      }
      for (std::size_t sign = 0; sign < 2; ++sign) {
        controller.set_parameters(mean + (sign == 0 ? 1.0 : -1.0) * p.refine_sigma * eps);
        fitness[2 * static_cast<std::size_t>(k) + sign] =
            mean_return(config, space, controller, episodes, periods);
      }
    }
    report.episodes += 2 * pairs * p.refine_starts;
    // Centred ranks in [−0.5, 0.5]: the step does not depend on the return's scale.
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) {
      return fitness[static_cast<std::size_t>(a)] < fitness[static_cast<std::size_t>(b)];
    });
    std::vector<double> rank(fitness.size());
    for (std::size_t r = 0; r < order.size(); ++r) {
      rank[static_cast<std::size_t>(order[r])] =
          static_cast<double>(r) / static_cast<double>(order.size() - 1) - 0.5;
    }
    Eigen::VectorXd gradient = Eigen::VectorXd::Zero(n);
    for (int k = 0; k < pairs; ++k) {
      const auto kk = static_cast<std::size_t>(k);
      gradient += (rank[2 * kk] - rank[2 * kk + 1]) * noise[kk];
    }
    gradient /= static_cast<double>(2 * pairs) * p.refine_sigma;
    // Adam ascent on the mean.
    constexpr double kBeta1 = 0.9;
    constexpr double kBeta2 = 0.999;
    m = kBeta1 * m + (1.0 - kBeta1) * gradient;
    v = kBeta2 * v + (1.0 - kBeta2) * gradient.cwiseProduct(gradient);
    const double c1 = 1.0 - std::pow(kBeta1, g);
    const double c2 = 1.0 - std::pow(kBeta2, g);
    mean.array() += p.refine_step * (m / c1).array() / ((v / c2).array().sqrt() + 1e-8);
    report.generations = g;
  }
  controller.set_parameters(mean);
  report.validation_return_after = mean_return(config, space, controller, validation, periods);
  report.episodes += 2 * p.refine_validation;
  report.kept = report.validation_return_after > report.validation_return_before;
  if (report.kept) {
    net.set_parameters(mean);
  }
  return report;
}

}  // namespace qbeam
