#include "qbeam/core/trial_learner.hpp"

#include <algorithm>
#include <cmath>

namespace qbeam {

TrialLearner::TrialLearner(const LearningSpace& space, QAgent& agent, const LearningParams& params)
    : space_(space), agent_(agent), params_(params) {}

void TrialLearner::begin_trial(int trial_index) {
  ended_ = TrialEnd::kRunning;
  iterations_ = 0;
  goal_run_ = 0;
  state_ = -1;
  action_ = -1;
  pending_reward_ = 0.0;
  angle_rad_ = 0.0;
  return_ = 0.0;
  const auto k = static_cast<double>(trial_index);
  epsilon_ =
      std::max(params_.epsilon_end, params_.epsilon_start * std::pow(params_.epsilon_decay, k));
  const double temperature = std::max(
      params_.temperature_end, params_.temperature_start * std::pow(params_.temperature_decay, k));
  agent_.set_exploration(epsilon_, temperature);
}

double TrialLearner::step(const Observation& observation) {
  if (ended_ != TrialEnd::kRunning) {
    return 0.0;
  }
  const int next_state = space_.state_of(observation);
  if (action_ >= 0) {
    // d. Q(s, a) := R(s) + γ max Q(s', ·)  — paper eq. (8)
    agent_.update(state_, action_, pending_reward_, next_state);
    return_ += pending_reward_;
    ++iterations_;
  }
  state_ = next_state;
  // Held for settle_iterations periods: that many + 1 observations in a row in the goal, so a
  // trial that starts in the goal still makes settle_iterations updates.
  goal_run_ = space_.in_goal(observation) ? goal_run_ + 1 : 0;
  if (goal_run_ > params_.settle_iterations) {
    ended_ = TrialEnd::kSettled;
  } else if (iterations_ >= params_.max_iterations) {
    ended_ = TrialEnd::kMaxIterations;
  }
  if (ended_ != TrialEnd::kRunning) {
    action_ = -1;
    angle_rad_ = 0.0;
    return 0.0;
  }
  // b. select the action; a. the reward of this state is paid with its update.
  action_ = agent_.select(state_);
  const double angle = space_.action_rad(action_);
  pending_reward_ = space_.reward(observation, angle, angle_rad_);
  angle_rad_ = angle;
  return angle;
}

}  // namespace qbeam
