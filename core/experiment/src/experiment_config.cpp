#include "qbeam/core/experiment_config.hpp"

#include <algorithm>
#include <array>
#include <cassert>
#include <vector>

namespace qbeam {
namespace {

using Binding = ParamBinding<ExperimentConfig>;

// SimulatedRig holds 16 commands in flight: the one just written and 15 earlier ones.
constexpr double kMaxCommandDelayPeriods = 15.0;

#define QBEAM_BIND(group, prefix, ...) \
  QBEAM_PARAM_BIND(ExperimentConfig, group., prefix, __VA_ARGS__)

#define QBEAM_BIND_PLANT(...) QBEAM_BIND(plant, "plant.", __VA_ARGS__)
#define QBEAM_BIND_SENSOR(...) QBEAM_BIND(sensor, "sensor.", __VA_ARGS__)
#define QBEAM_BIND_ESTIMATOR(...) QBEAM_BIND(estimator, "estimator.", __VA_ARGS__)
#define QBEAM_BIND_LEARN(...) QBEAM_BIND(learn, "learn.", __VA_ARGS__)
#define QBEAM_BIND_NET(...) QBEAM_BIND(net, "net.", __VA_ARGS__)
#define QBEAM_BIND_PID(...) QBEAM_BIND(pid, "pid.", __VA_ARGS__)
#define QBEAM_BIND_LQR(...) QBEAM_BIND(lqr, "lqr.", __VA_ARGS__)
#define QBEAM_BIND_EVAL(...) QBEAM_BIND(eval, "eval.", __VA_ARGS__)
#define QBEAM_BIND_RUN(...) QBEAM_BIND(run, "", __VA_ARGS__)

const std::vector<Binding> kBindings{
    QBEAM_PLANT_PARAMS(QBEAM_BIND_PLANT) QBEAM_SENSOR_PARAMS(QBEAM_BIND_SENSOR)
        QBEAM_ESTIMATOR_PARAMS(QBEAM_BIND_ESTIMATOR) QBEAM_LEARNING_PARAMS(QBEAM_BIND_LEARN)
            QBEAM_NETWORK_PARAMS(QBEAM_BIND_NET) QBEAM_PID_PARAMS(QBEAM_BIND_PID)
                QBEAM_LQR_PARAMS(QBEAM_BIND_LQR) QBEAM_EVALUATION_PARAMS(QBEAM_BIND_EVAL)
                    QBEAM_RUN_PARAMS(QBEAM_BIND_RUN)};

const ParamTable<ExperimentConfig> kTable{kBindings};

// The paper's protocol is the declared defaults.
constexpr std::array<std::string_view, 0> kPaper{};

// Velocity in the state, finer grids, a shorter period, ε-greedy exploration with the alpha
// rule, and value iteration on the estimated transition model after every trial (warm-started,
// to 0.1 % of the largest |Q|). Smaller angles in finer steps (1°) keep the greedy policy from
// overshooting; the tight band is the ±1 cm of the target this preset is held to.
constexpr std::array<std::string_view, 27> kFine{"learn.position_levels=41",
                                                 "learn.velocity_levels=15",
                                                 "learn.velocity_limit_cm_s=15",
                                                 "learn.action_levels=13",
                                                 "learn.action_limit_deg=6",
                                                 "learn.period_s=0.1",
                                                 "learn.update=alpha",
                                                 "learn.alpha=0.3",
                                                 "learn.selection=epsilon_greedy",
                                                 "learn.epsilon_start=0.5",
                                                 "learn.epsilon_end=0.05",
                                                 "learn.epsilon_decay=0.995",
                                                 "learn.tie_break=random",
                                                 "learn.trials=800",
                                                 "learn.max_iterations=400",
                                                 "learn.settle_iterations=30",
                                                 "learn.model=seed",
                                                 "learn.model_tolerance=1e-3",
                                                 "learn.angle_change_penalty_per_deg=2",
                                                 "net.hidden_units=10",
                                                 "net.inputs=observer",
                                                 "net.refine_generations=100",
                                                 "net.refine_final_error_per_cm=30000",
                                                 "eval.start_cm=15",
                                                 "eval.iterations=100",
                                                 "eval.settle_window_s=2",
                                                 "eval.band_percent=2.5"};

// The paper's scheme on a lightly damped rig: what five position-only states cannot do.
constexpr std::array<std::string_view, 3> kLightFriction{"plant.viscous_friction_per_s=0.5",
                                                         "plant.coulomb_friction_cm_s2=0",
                                                         "plant.breakaway_friction_cm_s2=0"};

// The paper's protocol on a reconstruction of the paper's rig, chosen on seeds 1-20 by
// examples/paper_rig_search.py (docs/MODEL.md, "The paper's rig, reconstructed"): a slow servo
// behind a command that arrives 55 ms late, a heavily damped rail with little rolling friction
// and a noisy reading; the method choices the paper leaves open, each read as the search chose.
constexpr std::array<std::string_view, 11> kPaperRig{"plant.command_delay_s=0.05479",
                                                     "plant.servo_time_constant_s=0.5751",
                                                     "plant.servo_rate_limit_deg_s=300",
                                                     "plant.viscous_friction_per_s=7.643",
                                                     "plant.coulomb_friction_cm_s2=1.808",
                                                     "plant.breakaway_friction_cm_s2=18.84",
                                                     "sensor.noise_cm=1.201",
                                                     "learn.action_grid=with_zero",
                                                     "learn.settle_iterations=20",
                                                     "net.samples_per_state=8",
                                                     "net.hidden_units=10"};

const std::array<Preset, 4> kPresets{
    Preset{"paper", "The paper's protocol: 5 states, 10 angles, greedy, eq. (8), 20 trials.",
           kPaper},
    Preset{"fine", "Position and velocity state, finer grids, 0.1 s period, ε-greedy, model.",
           kFine},
    Preset{"light-friction", "The paper's protocol on a lightly damped, frictionless rail.",
           kLightFriction},
    Preset{"paper-rig", "The paper's protocol on a reconstruction of the paper's rig (MODEL.md).",
           kPaperRig},
};

}  // namespace

const ParamTable<ExperimentConfig>& experiment_params() { return kTable; }

std::span<const Preset> presets() { return kPresets; }

const Preset* find_preset(std::string_view name) {
  for (const auto& preset : kPresets) {
    if (preset.name == name) {
      return &preset;
    }
  }
  return nullptr;
}

std::optional<std::string> apply_preset(ExperimentConfig& config, std::string_view name) {
  const Preset* preset = find_preset(name);
  if (preset == nullptr) {
    std::string known;
    for (const auto& p : kPresets) {
      known += (known.empty() ? "" : ", ") + std::string(p.name);
    }
    return "unknown preset '" + std::string(name) + "' (known: " + known + ")";
  }
  config = ExperimentConfig{};
  for (const auto& assignment : preset->overrides) {
    const auto eq = assignment.find('=');
    if (auto error = kTable.set(config, assignment.substr(0, eq), assignment.substr(eq + 1))) {
      return "preset " + std::string(name) + ": " + *error;
    }
  }
  return std::nullopt;
}

namespace {
constexpr std::array<std::string_view, 3> kUnidentifiedRigLqr{
    "lqr.design_viscous_friction_per_s=0.5", "lqr.angle_scale_fraction=2", "lqr.error_clip_cm=5"};
}  // namespace

std::span<const std::string_view> unidentified_rig_lqr() { return kUnidentifiedRigLqr; }

void apply_unidentified_rig_lqr(ExperimentConfig& config) {
  for (const auto& assignment : kUnidentifiedRigLqr) {
    const auto eq = assignment.find('=');
    [[maybe_unused]] const auto error =
        kTable.set(config, assignment.substr(0, eq), assignment.substr(eq + 1));
    assert(!error);
  }
}

void fit_actions_to_plant(ExperimentConfig& config) {
  config.learn.action_limit_rad =
      std::min(config.learn.action_limit_rad, config.plant.angle_limit_rad);
}

std::optional<std::string> validate(const ExperimentConfig& config) {
  const double length = config.plant.beam_length_m;
  const auto cm = [](double m) { return std::to_string(m / kMPerCm); };
  if (config.learn.setpoint_m > length) {
    return "learn.setpoint_cm: " + cm(config.learn.setpoint_m) + " is beyond the beam (" +
           cm(length) + " cm)";
  }
  if (config.plant.breakaway_friction_m_s2 < config.plant.coulomb_friction_m_s2) {
    return "plant.breakaway_friction_cm_s2: " + cm(config.plant.breakaway_friction_m_s2) +
           " is below plant.coulomb_friction_cm_s2 (" + cm(config.plant.coulomb_friction_m_s2) +
           "); a resting ball is held at least as hard as a rolling one is slowed";
  }
  if (config.plant.command_delay_s > kMaxCommandDelayPeriods * config.learn.period_s) {
    return "plant.command_delay_s: " + std::to_string(config.plant.command_delay_s) +
           " s is more than " + std::to_string(static_cast<int>(kMaxCommandDelayPeriods)) +
           " control periods (learn.period_s " + std::to_string(config.learn.period_s) +
           " s); the simulated rig holds at most 16 commands in flight";
  }
  if (config.learn.start_min_m > config.learn.start_max_m) {
    return "learn.start_min_cm: larger than learn.start_max_cm";
  }
  if (config.learn.start_max_m > length) {
    return "learn.start_max_cm: beyond the beam (" + cm(length) + " cm)";
  }
  if (config.eval.start_m > length) {
    return "eval.start_cm: beyond the beam (" + cm(length) + " cm)";
  }
  if (config.net.inputs == NetworkInputs::kObserver && config.learn.velocity_levels < 2) {
    return "net.inputs: observer needs a velocity in the state (learn.velocity_levels > 1): the "
           "network is fitted to the table's policy over position and velocity";
  }
  if (config.learn.epsilon_end > config.learn.epsilon_start) {
    return "learn.epsilon_end: larger than learn.epsilon_start";
  }
  const double states = static_cast<double>(config.learn.position_levels) *
                        static_cast<double>(config.learn.velocity_levels);
  if (states * config.learn.action_levels > 1e7) {
    return "learn.position_levels: the Q table would exceed 10^7 entries";
  }
  if (config.learn.model != ModelUse::kOff && states * states * config.learn.action_levels > 5e7) {
    return "learn.model: the transition model would exceed 5·10^7 counts; use fewer levels";
  }
  return std::nullopt;
}

}  // namespace qbeam
