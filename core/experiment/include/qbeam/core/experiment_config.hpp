#pragma once
/// @file Everything an experiment depends on, its one parameter table, and the presets.

#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/controller.hpp"
#include "qbeam/core/learning_params.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/network_fit.hpp"
#include "qbeam/core/params.hpp"
#include "qbeam/core/pid_controller.hpp"
#include "qbeam/core/sensor_model.hpp"

namespace qbeam {

// clang-format off
#define QBEAM_EVALUATION_PARAMS(X) \
  X(double, start_m, "start_cm", "cm", kMPerCm, 5.0, 0.0, 200.0, \
    "Where the ball rests when each controller's evaluation run starts.") \
  X(int, iterations, "iterations", "", 1.0, 120.0, 2.0, 1e6, \
    "Length of an evaluation run in control periods.") \
  X(double, settle_window_s, "settle_window_s", "s", 1.0, 3.0, 0.0, 1000.0, \
    "The settled position is the mean over this final stretch of the run.") \
  X(double, band_fraction, "band_percent", "%", 0.01, 2.0, 0.01, 50.0, \
    "Tight settling band: setpoint ± this share of the beam length (the paper's band is the goal state).")

#define QBEAM_RUN_PARAMS(X) \
  X(std::int64_t, seed, "seed", "", 1.0, 1.0, 0.0, 9007199254740991.0, \
    "Seed of every random stream (starts, exploration, sensor noise, network initialisation).")
// clang-format on

struct EvaluationParams {
  QBEAM_EVALUATION_PARAMS(QBEAM_PARAM_MEMBER)
};
struct RunParams {
  QBEAM_RUN_PARAMS(QBEAM_PARAM_MEMBER)
};

struct ExperimentConfig {
  BallBeamParams plant;
  SensorParams sensor;
  EstimatorParams estimator;
  LearningParams learn;
  NetworkParams net;
  PidParams pid;
  LqrParams lqr;
  EvaluationParams eval;
  RunParams run;
};

/// Every key of an experiment, e.g. "plant.viscous_friction_per_s", "learn.trials".
const ParamTable<ExperimentConfig>& experiment_params();

/// A named learning setup: overrides on top of the declared defaults.
struct Preset {
  std::string_view name;
  std::string_view summary;
  std::span<const std::string_view> overrides;  ///< "key=value"
};
std::span<const Preset> presets();
const Preset* find_preset(std::string_view name);

/// Defaults, then the preset's overrides. An unknown preset is an error naming it.
std::optional<std::string> apply_preset(ExperimentConfig& config, std::string_view name);

/// The LQR of a rig whose model is not identified yet (docs/MODEL.md, "The LQR of a rig not yet
/// identified"): designed for the light end of a bench rig's viscous friction, with a softer
/// angle cost and a longer error clip, so that it places and catches the ball on any rig of that
/// range. "key=value" assignments over the lqr.* keys.
std::span<const std::string_view> unidentified_rig_lqr();
/// Applies unidentified_rig_lqr() to `config`.
void apply_unidentified_rig_lqr(ExperimentConfig& config);

/// Checks between keys (setpoint on the beam, start range ordered, model size bounded).
std::optional<std::string> validate(const ExperimentConfig& config);
/// The learned actions never beyond what the plant can tilt: learn.action_limit_deg at most
/// plant.angle_limit_deg. Every configuration is built through it before validate(), offline and
/// in the daemon alike, so that a table learned on a plant's limit is on the grid of a daemon
/// with that limit (a rig's calibration may lower it: servo.beam_limit_deg).
void fit_actions_to_plant(ExperimentConfig& config);

}  // namespace qbeam
