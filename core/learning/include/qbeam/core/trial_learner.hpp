#pragma once
/// @file One learning trial of the paper's Table 2, step 4, driven one period at a time.

#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/q_agent.hpp"

namespace qbeam {

enum class TrialEnd { kRunning, kSettled, kMaxIterations };
constexpr std::array<std::string_view, 3> kTrialEndNames{"running", "settled", "max_iterations"};

/// Runs the inner loop of Table 2 against whatever produces observations (the offline runner,
/// or the daemon's real-time loop): each step() learns from the outcome of the previous action
/// and chooses the next one.
/// @note step() is real-time safe.
class TrialLearner {
 public:
  TrialLearner(const LearningSpace& space, QAgent& agent, const LearningParams& params);

  /// Starts trial `trial_index` (0-based); sets that trial's exploration from the schedule.
  void begin_trial(int trial_index);
  /// One iteration: a. reward R(s) (eq. 7), d. update Q of the previous (s, a) with s' = this
  /// state (eq. 8), then b. select the next action. Returns the beam angle to command, rad
  /// (level once the trial has ended).
  double step(const Observation& observation);
  /// Table 2's trial limits for the trials begun from now on. @note Real-time safe.
  void set_limits(int max_iterations, int settle_iterations) {
    params_.max_iterations = max_iterations;
    params_.settle_iterations = settle_iterations;
  }
  [[nodiscard]] int max_iterations() const { return params_.max_iterations; }
  [[nodiscard]] int settle_iterations() const { return params_.settle_iterations; }

  [[nodiscard]] TrialEnd ended() const { return ended_; }
  /// Q updates so far in this trial (= actions whose outcome was seen).
  [[nodiscard]] int iterations() const { return iterations_; }
  /// Sum of the rewards of this trial's updates.
  [[nodiscard]] double trial_return() const { return return_; }
  [[nodiscard]] int state() const { return state_; }
  [[nodiscard]] int action() const { return action_; }
  [[nodiscard]] double epsilon() const { return epsilon_; }

 private:
  const LearningSpace& space_;
  QAgent& agent_;
  LearningParams params_;
  TrialEnd ended_ = TrialEnd::kRunning;
  int iterations_ = 0;
  int goal_run_ = 0;
  int state_ = -1;
  int action_ = -1;
  double pending_reward_ = 0.0;
  double angle_rad_ = 0.0;
  double return_ = 0.0;
  double epsilon_ = 0.0;
};

}  // namespace qbeam
