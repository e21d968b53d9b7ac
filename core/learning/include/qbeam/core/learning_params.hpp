#pragma once
/// @file The learning setup: discretisation, reward, update rule, exploration and the trial
/// protocol of the paper's Table 2.

#include <algorithm>
#include <array>
#include <span>
#include <string_view>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/params.hpp"

namespace qbeam {

/// How a sample updates Q.
enum class UpdateRule {
  kPaper,  ///< eq. (8) as printed: Q(x,θ) := R(x) + γ max Q(x',θ')
  kAlpha,  ///< Q += α (R + γ max Q(x',θ') − Q)
};
/// How an action is chosen while learning.
enum class Selection {
  kGreedy,         ///< the paper: argmax Q (Table 2, step 4.iii.b)
  kEpsilonGreedy,  ///< random action with probability ε, decayed per trial
  kBoltzmann,      ///< softmax of Q / temperature (the paper's introduction, [9])
};
/// Which beam angles the learner's action levels are (the paper: "10 actions" over ±20°).
enum class ActionGrid {
  kEndpoints,  ///< evenly spaced over ±limit, both ends included (10: ±2.22°, …, ±20°; no 0°)
  kCentres,    ///< the centres of equal bins over ±limit (10: ±2°, ±6°, …, ±18°)
  kWithZero,  ///< 2·limit/levels apart from −limit (10: −20°, −16°, …, 0°, …, 16°)
};
/// Which action wins when several share the largest Q.
enum class TieBreak { kFirst, kRandom };
/// Use of a transition model estimated from the samples (the paper's eqs. (3)–(4)).
enum class ModelUse {
  kOff,
  kSeed,    ///< value iteration after every trial, so the next trial starts from it
  kRefine,  ///< value iteration once, after the last trial
};

/// When learning ends (the paper, section 5: "After enough trials, the Q matrix is obtained and
/// the learning is stopped"; Table 2: "Until Trials exhaust").
enum class LearnUntil {
  kTrials,  ///< after learn.trials trials (the paper's single session)
  /// rounds of learn.trials trials until a learned controller passes the gate (settled and held
  /// from every standard start, never at an end stop), with a fresh Q every
  /// learn.restart_rounds rounds, at most learn.max_rounds rounds
  kGate,
};

/// How the ball gets to each trial's random start (Table 2, step 4.i: "locating the ball randomly
/// on the beam").
enum class Placement {
  kAuto,  ///< a plant that can place the ball (the simulation) does; a rig is placed by kBaseline
  kBaseline,  ///< the stabilising baseline (LQR) carries the ball there and waits until it rests
  kManual,    ///< a person puts it there and says so (POST /api/v1/trials/continue)
};

constexpr std::array<std::string_view, 2> kUpdateRuleNames{"paper", "alpha"};
constexpr std::array<std::string_view, 3> kSelectionNames{"greedy", "epsilon_greedy", "boltzmann"};
constexpr std::array<std::string_view, 2> kTieBreakNames{"first", "random"};
constexpr std::array<std::string_view, 3> kActionGridNames{"endpoints", "centres", "with_zero"};
constexpr std::array<std::string_view, 3> kModelUseNames{"off", "seed", "refine"};
constexpr std::array<std::string_view, 3> kPlacementNames{"auto", "baseline", "manual"};
constexpr std::array<std::string_view, 2> kLearnUntilNames{"trials", "gate"};
constexpr std::span<const std::string_view> choice_names(UpdateRule) { return kUpdateRuleNames; }
constexpr std::span<const std::string_view> choice_names(Selection) { return kSelectionNames; }
constexpr std::span<const std::string_view> choice_names(TieBreak) { return kTieBreakNames; }
constexpr std::span<const std::string_view> choice_names(ActionGrid) { return kActionGridNames; }
constexpr std::span<const std::string_view> choice_names(ModelUse) { return kModelUseNames; }
constexpr std::span<const std::string_view> choice_names(Placement) { return kPlacementNames; }
constexpr std::span<const std::string_view> choice_names(LearnUntil) { return kLearnUntilNames; }

inline constexpr double kPerCmToPerM = 1.0 / kMPerCm;
inline constexpr double kPerDegToPerRad = 1.0 / kRadPerDeg;

// clang-format off
#define QBEAM_LEARNING_PARAMS(X) \
  X(int, position_levels, "position_levels", "", 1.0, 5.0, 2.0, 401.0, \
    "Levels of the ball-position state over the beam (paper: 5 of 8 cm).") \
  X(int, velocity_levels, "velocity_levels", "", 1.0, 1.0, 1.0, 401.0, \
    "Levels of the ball-velocity state; 1 leaves velocity out of the state (the paper).") \
  X(double, velocity_limit_m_s, "velocity_limit_cm_s", "cm/s", kMPerCm, 30.0, 0.1, 1000.0, \
    "Velocity grid range ±this; faster balls clamp to the end levels.") \
  X(int, action_levels, "action_levels", "", 1.0, 10.0, 2.0, 201.0, \
    "Beam angles the learner chooses from, placed by action_grid (paper: 10).") \
  X(double, action_limit_rad, "action_limit_deg", "deg", kRadPerDeg, 20.0, 0.1, 45.0, \
    "Largest beam angle the learner commands (paper: 20).") \
  X(ActionGrid, action_grid, "action_grid", "", 1.0, 0.0, 0.0, 2.0, \
    "Which angles the action levels are: endpoints = evenly spaced over ±action_limit_deg, both ends included (10: ±2.22 … ±20, no 0); centres = the centres of equal bins over it (10: ±2, ±6 … ±18); with_zero = 2·action_limit_deg/action_levels apart from −action_limit_deg (10: −20, −16 … 0 … 16).") \
  X(double, setpoint_m, "setpoint_cm", "cm", kMPerCm, 20.0, 0.0, 200.0, \
    "Desired ball position x_desired; its position level is the goal state (paper: 20).") \
  X(double, gamma, "gamma", "", 1.0, 0.99, 0.0, 1.0, \
    "Discount factor γ (paper: 0.99).") \
  X(UpdateRule, update, "update", "", 1.0, 0.0, 0.0, 1.0, \
    "Update rule: paper = eq. (8) as printed, alpha = Q += α(target − Q).") \
  X(double, alpha, "alpha", "", 1.0, 0.5, 0.0, 1.0, \
    "Learning rate α of the alpha rule.") \
  X(Selection, selection, "selection", "", 1.0, 0.0, 0.0, 2.0, \
    "Action selection while learning: greedy (paper), epsilon_greedy or boltzmann.") \
  X(TieBreak, tie_break, "tie_break", "", 1.0, 0.0, 0.0, 1.0, \
    "Which of several equal-best actions is taken: first (lowest angle) or random.") \
  X(double, epsilon_start, "epsilon_start", "", 1.0, 0.3, 0.0, 1.0, \
    "ε of ε-greedy in the first trial.") \
  X(double, epsilon_end, "epsilon_end", "", 1.0, 0.01, 0.0, 1.0, \
    "Floor of ε.") \
  X(double, epsilon_decay, "epsilon_decay", "", 1.0, 0.95, 0.0, 1.0, \
    "Factor on ε after each trial.") \
  X(double, temperature_start, "temperature_start", "", 1.0, 200.0, 1e-6, 1e9, \
    "Boltzmann temperature in the first trial, in reward units.") \
  X(double, temperature_end, "temperature_end", "", 1.0, 1.0, 1e-6, 1e9, \
    "Floor of the Boltzmann temperature.") \
  X(double, temperature_decay, "temperature_decay", "", 1.0, 0.9, 0.0, 1.0, \
    "Factor on the temperature after each trial.") \
  X(double, reward_per_m, "reward_per_cm", "1/cm", kPerCmToPerM, 100.0, 0.0, 1e6, \
    "Eq. (7): R = −this·|x_desired − x| with x in cm (paper: 100).") \
  X(double, angle_penalty_per_rad, "angle_penalty_per_deg", "1/deg", kPerDegToPerRad, 0.0, 0.0, 1e6, \
    "Extra reward term −this·|θ| (0 in the paper).") \
  X(double, angle_change_penalty_per_rad, "angle_change_penalty_per_deg", "1/deg", kPerDegToPerRad, 0.0, 0.0, 1e6, \
    "Extra reward term −this·|θ − θ_previous| (0 in the paper).") \
  X(int, trials, "trials", "", 1.0, 20.0, 1.0, 1e6, \
    "Learning trials; Q is carried over from one to the next (paper: 20).") \
  X(LearnUntil, until, "until", "", 1.0, 0.0, 0.0, 1.0, \
    "When learning ends: trials = after learn.trials trials (the paper); gate = rounds of learn.trials trials until a learned controller passes the gate, Q carried over, a fresh Q every restart_rounds rounds (in qbeamd serve each round is a learning session of its own). qbeamd serve defaults to gate, qbeamd experiment to trials.") \
  X(int, max_rounds, "max_rounds", "", 1.0, 12.0, 1.0, 10000.0, \
    "learn.until=gate: rounds of learn.trials trials at most, restarts included; then the fallback holds the ball.") \
  X(int, restart_rounds, "restart_rounds", "", 1.0, 4.0, 1.0, 10000.0, \
    "learn.until=gate: rounds with one Q before learning starts again from a fresh Q with a new derived seed (Q stops improving past about 80 trials).") \
  X(int, max_iterations, "max_iterations", "", 1.0, 1000.0, 1.0, 1e7, \
    "Iterations after which a trial ends (paper: 1000).") \
  X(int, later_max_iterations, "later_max_iterations", "", 1.0, 200.0, 0.0, 1e7, \
    "learn.until=gate: the rounds after the first end a trial after this many iterations when it is fewer than max_iterations (0: max_iterations). A trial that does not settle in 200 periods rarely teaches more than its first 200; it was the bulk of the plant time of the seeds that took longest.") \
  X(int, settle_iterations, "settle_iterations", "", 1.0, 10.0, 1.0, 1e6, \
    "A trial also ends once the ball has stayed in the goal state for this many periods; a controller is settled when it holds its band as long.") \
  X(double, period_s, "period_s", "s", 1.0, 0.3192, 0.0005, 10.0, \
    "Control and learning period (paper: 0.3192).") \
  X(double, start_min_m, "start_min_cm", "cm", kMPerCm, 0.0, 0.0, 200.0, \
    "Each trial places the ball uniformly at random in [start_min_cm, start_max_cm].") \
  X(double, start_max_m, "start_max_cm", "cm", kMPerCm, 40.0, 0.0, 200.0, \
    "Upper end of the random start range.") \
  X(Placement, placement, "placement", "", 1.0, 0.0, 0.0, 2.0, \
    "How the ball gets to each trial's start: auto (the simulation places it, a rig uses baseline), baseline (the LQR carries it there and waits for rest) or manual (a person, then POST /api/v1/trials/continue).") \
  X(double, placement_tolerance_m, "placement_tolerance_cm", "cm", kMPerCm, 1.0, 0.05, 20.0, \
    "Baseline placement: the ball counts as there within this distance of the start.") \
  X(double, placement_rest_speed_m_s, "placement_rest_speed_cm_s", "cm/s", kMPerCm, 1.0, 0.01, 100.0, \
    "Baseline placement: at rest when the readings of the last placement_rest_s spread no more than this speed covers in that time, plus 4 sigma of the sensor noise.") \
  X(double, placement_rest_s, "placement_rest_s", "s", 1.0, 1.0, 0.0, 60.0, \
    "Baseline placement: how long the ball must stay there and at rest before the trial starts.") \
  X(double, placement_timeout_s, "placement_timeout_s", "s", 1.0, 30.0, 0.1, 3600.0, \
    "Baseline placement: an attempt that has not brought the ball to rest at its start by then is retried.") \
  X(int, placement_attempts, "placement_attempts", "", 1.0, 3.0, 1.0, 100.0, \
    "Baseline placement: attempts per trial before the session pauses (POST /api/v1/trials/continue tries again).") \
  X(ModelUse, model, "model", "", 1.0, 0.0, 0.0, 2.0, \
    "Value iteration on the transition model estimated from the samples: off, seed or refine.") \
  X(int, model_sweeps, "model_sweeps", "", 1.0, 500.0, 1.0, 1e6, \
    "Largest number of value-iteration sweeps per run of the model.") \
  X(double, model_tolerance, "model_tolerance", "", 1.0, 1e-6, 1e-12, 1.0, \
    "Value iteration stops once no Q moved by more than this share of the largest |Q| in a sweep.")
// clang-format on

struct LearningParams {
  QBEAM_LEARNING_PARAMS(QBEAM_PARAM_MEMBER)
};

/// learn.until=gate: the iterations after which a trial of a round after the first ends, when
/// the first round's end after `first_round_max` (learn.later_max_iterations, never more).
inline int later_max_iterations(const LearningParams& learn, int first_round_max) {
  return learn.later_max_iterations > 0 ? std::min(learn.later_max_iterations, first_round_max)
                                        : first_round_max;
}

}  // namespace qbeam
