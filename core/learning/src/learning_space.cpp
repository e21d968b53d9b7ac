#include "qbeam/core/learning_space.hpp"

#include <array>
#include <cmath>

namespace qbeam {
namespace {

StateGrid make_grid(const LearningParams& params, double beam_length_m) {
  std::array<Grid1D, 2> dims{Grid1D(0.0, beam_length_m, params.position_levels),
                             velocity_grid(params)};
  return StateGrid(std::span<const Grid1D>(dims.data(), params.velocity_levels > 1 ? 2U : 1U));
}

}  // namespace

Grid1D velocity_grid(const LearningParams& params) {
  return {-params.velocity_limit_m_s, params.velocity_limit_m_s, params.velocity_levels};
}

LearningSpace::LearningSpace(const LearningParams& params, double beam_length_m)
    : params_(params),
      grid_(make_grid(params, beam_length_m)),
      angles_rad_(static_cast<std::size_t>(params.action_levels)),
      goal_level_(grid_.dim(0).index(params.setpoint_m)) {
  const double limit = params.action_limit_rad;
  const auto levels = static_cast<double>(params.action_levels);
  switch (params.action_grid) {
    case ActionGrid::kEndpoints:
      linspace(-limit, limit, angles_rad_);
      break;
    case ActionGrid::kCentres:
      linspace(-limit * (levels - 1.0) / levels, limit * (levels - 1.0) / levels, angles_rad_);
      break;
    case ActionGrid::kWithZero:
      linspace(-limit, limit - 2.0 * limit / levels, angles_rad_);
      break;
  }
}

int LearningSpace::state_of(const Observation& observation) const {
  const std::array<double, 2> point{observation.position_m, observation.velocity_m_s};
  return grid_.index(point);
}

bool LearningSpace::in_goal(const Observation& observation) const {
  return grid_.dim(0).index(observation.position_m) == goal_level_;
}

double LearningSpace::reward(const Observation& observation, double angle_rad,
                             double previous_angle_rad) const {
  // Eq. (7) (reward_per_m is the paper's 100 per cm, in SI).
  return -params_.reward_per_m * std::abs(params_.setpoint_m - observation.position_m) -
         params_.angle_penalty_per_rad * std::abs(angle_rad) -
         params_.angle_change_penalty_per_rad * std::abs(angle_rad - previous_angle_rad);
}

}  // namespace qbeam
