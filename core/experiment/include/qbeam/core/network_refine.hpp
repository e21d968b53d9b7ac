#pragma once
/// @file Learning trials that refine the fitted network's weights directly (docs/MODEL.md,
/// "Refining the network"): an evolution strategy on the return of eq. (7).

#include <cstdint>
#include <functional>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/mlp.hpp"
#include "qbeam/core/network_controller.hpp"

namespace qbeam {

struct RefineReport {
  int generations = 0;
  /// Simulated trials run, validation included.
  int episodes = 0;
  /// Mean return per validation trial of the fitted network.
  double validation_return_before = 0.0;
  /// The same of the refined one.
  double validation_return_after = 0.0;
  /// Whether the refined weights replaced the fitted ones.
  bool kept = false;
  /// `cancelled` said stop before the last generation: the fitted weights kept.
  bool cancelled = false;
};

/// The trials refine_network's generations run (validation aside): 0 when it is off.
int refinement_trials(const NetworkParams& params);

/// Runs config.net.refine_generations generations of an antithetic evolution strategy on `net`'s
/// parameters: each candidate drives config.net.refine_starts trials from random starts (the
/// same starts and sensor noise for every candidate of a generation), scored by the learning
/// return (eq. 7 with the configured angle penalties) less net.refine_overshoot_per_cm for each
/// cm the simulated ball went past the setpoint; the mean moves along the rank-weighted
/// perturbations (Adam). The refined weights replace the fitted ones only if their mean return
/// over a separate set of validation trials is higher. `cancelled`, if given, is asked before
/// each generation (a daemon shutting down): once it says true the fitted weights stay. The trials
/// run on config.plant at config.learn.period_s, the network driven as make_network_controller
/// drives it (on config.net.inputs). A trial also loses net.refine_final_error_per_cm for each cm
/// of the ball's mean error over its second half.
RefineReport refine_network(const ExperimentConfig& config, const LearningSpace& space, Mlp& net,
                            std::uint64_t seed, const std::function<bool()>& cancelled = {});

}  // namespace qbeam
