#pragma once
/// @file The discretised state and action spaces and the reward of the learning problem.

#include <vector>

#include "qbeam/core/controller.hpp"
#include "qbeam/core/grid.hpp"
#include "qbeam/core/learning_params.hpp"

namespace qbeam {

/// The velocity levels of the state (eq. grid of the fine preset): [−limit, limit] in
/// params.velocity_levels, m/s. The state has velocity only when there is more than one level.
Grid1D velocity_grid(const LearningParams& params);

/// Maps observations to states (position, optionally velocity), actions to beam angles, and
/// scores observations with the paper's reward.
/// @note state_of(), in_goal() and reward() are real-time safe.
class LearningSpace {
 public:
  LearningSpace(const LearningParams& params, double beam_length_m);

  [[nodiscard]] const StateGrid& grid() const { return grid_; }
  [[nodiscard]] int states() const { return grid_.size(); }
  [[nodiscard]] int actions() const { return static_cast<int>(angles_rad_.size()); }
  [[nodiscard]] double action_rad(int action) const {
    return angles_rad_[static_cast<std::size_t>(action)];
  }
  [[nodiscard]] const std::vector<double>& action_angles_rad() const { return angles_rad_; }
  [[nodiscard]] bool uses_velocity() const { return grid_.dims() > 1; }

  [[nodiscard]] int state_of(const Observation& observation) const;
  /// The goal state of the paper: the position level that holds the setpoint.
  [[nodiscard]] int goal_position_level() const { return goal_level_; }
  [[nodiscard]] bool in_goal(const Observation& observation) const;
  /// The position band [lo, hi] of the goal level, in m.
  [[nodiscard]] double goal_lo_m() const { return grid_.dim(0).edge(goal_level_); }
  [[nodiscard]] double goal_hi_m() const { return grid_.dim(0).edge(goal_level_ + 1); }

  /// Eq. (7), R = −k·|x_desired − x| in the paper's units, plus the optional angle penalties.
  [[nodiscard]] double reward(const Observation& observation, double angle_rad,
                              double previous_angle_rad) const;

 private:
  LearningParams params_;
  StateGrid grid_;
  std::vector<double> angles_rad_;
  int goal_level_ = 0;
};

}  // namespace qbeam
