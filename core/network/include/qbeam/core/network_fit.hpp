#pragma once
/// @file Fitting the network to (state → policy angle) pairs: Levenberg–Marquardt and Adam.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string_view>

#include "qbeam/core/mlp.hpp"
#include "qbeam/core/params.hpp"

namespace qbeam {

enum class Trainer {
  kLevenbergMarquardt,  ///< what MATLAB's fitting tools use by default for such nets
  kAdam,                ///< first-order, for larger data sets
};
constexpr std::array<std::string_view, 2> kTrainerNames{"lm", "adam"};
constexpr std::span<const std::string_view> choice_names(Trainer) { return kTrainerNames; }

/// Where the network's inputs come from.
enum class NetworkInputs {
  kReadings,  ///< the reading and its filtered finite difference (the paper's)
  /// the model's Kalman estimate (BallObserver, eq. M4) of position, velocity and the beam's
  /// angle: a network of three inputs
  kObserver,
};
constexpr std::array<std::string_view, 2> kNetworkInputsNames{"readings", "observer"};
constexpr std::span<const std::string_view> choice_names(NetworkInputs) {
  return kNetworkInputsNames;
}

// clang-format off
#define QBEAM_NETWORK_PARAMS(X) \
  X(int, hidden_units, "hidden_units", "", 1.0, 10.0, 1.0, 256.0, \
    "tanh units in the hidden layer.") \
  X(int, samples_per_state, "samples_per_state", "", 1.0, 1.0, 1.0, 64.0, \
    "Points per state and dimension the network is fitted on, each with its state's greedy angle: 1 = the state's centre; k > 1 = k evenly spaced inside it (the greedy policy sampled densely along the beam).") \
  X(NetworkInputs, inputs, "inputs", "", 1.0, 0.0, 0.0, 1.0, \
    "What the network reads: readings (the position reading and its finite-difference velocity, the paper's) or observer (the plant model's Kalman estimate of position, velocity and beam angle; needs learn.velocity_levels > 1).") \
  X(Trainer, trainer, "trainer", "", 1.0, 0.0, 0.0, 1.0, \
    "Fitting method: lm (Levenberg–Marquardt) or adam.") \
  X(int, iterations, "iterations", "", 1.0, 300.0, 1.0, 1e6, \
    "Levenberg–Marquardt iterations, or Adam epochs (full batch).") \
  X(double, learning_rate, "learning_rate", "", 1.0, 0.01, 1e-8, 1.0, \
    "Adam step size.") \
  X(double, weight_decay, "weight_decay", "", 1.0, 1e-4, 0.0, 10.0, \
    "L2 penalty on the parameters, relative to the mean squared error in normalised units.") \
  X(int, min_visits, "min_visits", "", 1.0, 1.0, 1.0, 1e9, \
    "A state enters the fit only if it was updated at least this often while learning.") \
  X(int, refine_generations, "refine_generations", "", 1.0, 0.0, 0.0, 1e6, \
    "Generations of learning trials that refine the fitted network's weights (evolution strategy on the return of eq. 7); 0 = none (the paper).") \
  X(int, refine_pairs, "refine_pairs", "", 1.0, 16.0, 1.0, 1e4, \
    "Refinement: antithetic pairs of perturbed networks per generation.") \
  X(int, refine_starts, "refine_starts", "", 1.0, 4.0, 1.0, 1e4, \
    "Refinement: trials from random starts per perturbed network (the same for all of a generation).") \
  X(int, refine_validation, "refine_validation", "", 1.0, 32.0, 1.0, 1e5, \
    "Refinement: validation trials that decide whether the refined weights replace the fitted ones.") \
  X(double, refine_episode_s, "refine_episode_s", "s", 1.0, 10.0, 0.01, 1e4, \
    "Refinement: length of each trial.") \
  X(double, refine_sigma, "refine_sigma", "", 1.0, 0.05, 1e-6, 10.0, \
    "Refinement: standard deviation of the perturbation of each (normalised) weight.") \
  X(double, refine_overshoot_per_cm, "refine_overshoot_per_cm", "1/cm", 1.0, 30000.0, 0.0, 1e9, \
    "Refinement: a trial's score also loses this much per cm the simulated ball went past the setpoint (its true position: a noise peak is no overshoot).") \
  X(double, refine_final_error_per_cm, "refine_final_error_per_cm", "1/cm", 1.0, 0.0, 0.0, 1e9, \
    "Refinement: a trial's score also loses this much per cm between the setpoint and the simulated ball's mean position over the trial's second half (a ball held short by friction).") \
  X(double, refine_step, "refine_step", "", 1.0, 0.01, 1e-8, 10.0, \
    "Refinement: Adam step size on the weights.") \
  X(double, rig_refine_overshoot_per_cm, "rig_refine_overshoot_per_cm", "1/cm", 1.0, 3000.0, 0.0, 1e9, \
    "The robustness table's network_rig: the overshoot weight of its refinement on each rig's model (the grid's target counts no overshoot).") \
  X(double, rig_refine_refit_decay, "rig_refine_refit_decay", "", 1.0, 0.1, 0.0, 10.0, \
    "The robustness table's network_rig: before its refinement on each rig's model the network is fitted again from a fresh start, with this weight decay, to its own output over its input ranges (refit_network: the same policy with its hidden units out of saturation, which the refinement can move); 0 = refine the network as learned.")
// clang-format on

struct NetworkParams {
  QBEAM_NETWORK_PARAMS(QBEAM_PARAM_MEMBER)
};

struct FitReport {
  int iterations = 0;
  double rmse = 0.0;           ///< root-mean-square error over the data, output units
  double max_abs_error = 0.0;  ///< output units
};

/// Fits `net` (its ranges already set) to inputs (rows = samples) → targets, starting from a
/// seeded Nguyen–Widrow initialisation. Minimises mean squared error in normalised units plus
/// weight_decay·|p|²/P.
FitReport fit_network(Mlp& net, const Eigen::MatrixXd& inputs, const Eigen::VectorXd& targets,
                      const NetworkParams& params, std::uint64_t seed);

/// A network of `net`'s shape and ranges, fitted (fit_network with `params` but `weight_decay`)
/// from a fresh seeded start to `net`'s output clipped to ±limit_rad on a grid over its input
/// ranges: 21 points on the first input, 15 on the second, 5 on each further one. A network
/// fitted to a step-shaped policy has steep hidden units, saturated over most of its inputs,
/// where a small change of weights changes nothing; the refit computes about the same policy
/// with the weight decay holding its weights small. `report`, if given, gets the fit's error
/// against `net`'s clipped output.
Mlp refit_network(const Mlp& net, double limit_rad, const NetworkParams& params,
                  double weight_decay, std::uint64_t seed, FitReport* report = nullptr);

}  // namespace qbeam
