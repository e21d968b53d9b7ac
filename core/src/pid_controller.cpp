#include "qbeam/core/pid_controller.hpp"

#include <algorithm>

namespace qbeam {

double PidController::update(const Observation& observation, double dt_s) {
  const double error = setpoint_m_ - observation.position_m;
  integral_rad_ = std::clamp(integral_rad_ + params_.ki_rad_per_m_s * error * dt_s,
                             -params_.integral_limit_rad, params_.integral_limit_rad);
  const double angle = params_.kp_rad_per_m * error + integral_rad_ -
                       params_.kd_rad_s_per_m * observation.velocity_m_s;
  return std::clamp(angle, -limit_rad_, limit_rad_);
}

}  // namespace qbeam
