#include "qbeam/core/pid_controller.hpp"

#include <algorithm>
#include <cmath>

#include "qbeam/core/lqr_controller.hpp"

namespace qbeam {

PidGains design_pid_gains(const PidParams& params, const BallBeamParams& plant, double period_s,
                          double limit_rad) {
  // A PID has no beam-angle state: design on the model whose servo follows at once (eq. M7).
  BallBeamParams no_lag = plant;
  no_lag.servo_time_constant_s = 0.0;
  const Eigen::RowVector3d k = design_lqr_gain(no_lag, period_s, params.position_scale_m,
                                               params.angle_scale_fraction * limit_rad);
  PidGains gains;
  gains.kp_rad_per_m = params.kp_rad_per_m > 0.0 ? params.kp_rad_per_m : k(0);
  gains.kd_rad_s_per_m = params.kd_rad_s_per_m > 0.0 ? params.kd_rad_s_per_m : std::max(k(1), 0.0);
  gains.ki_rad_per_m_s = params.ki_rad_per_m_s;
  return gains;
}

PidController::PidController(const PidParams& params, const BallBeamParams& plant,
                             const SensorParams& sensor, double period_s, double setpoint_m,
                             double limit_rad)
    : params_(params),
      gains_(design_pid_gains(params, plant, period_s, limit_rad)),
      observer_(plant, sensor, period_s),
      friction_(plant, params.friction_band_m),
      setpoint_m_(setpoint_m),
      limit_rad_(limit_rad) {}

double PidController::update(const Observation& observation, double dt_s) {
  const Eigen::Vector3d& z = observer_.correct(observation.position_m);
  const double error = setpoint_m_ - z(0);
  if (std::abs(error) > params_.friction_band_m) {
    const double beyond = error - std::copysign(params_.friction_band_m, error);
    integral_rad_ = std::clamp(integral_rad_ + gains_.ki_rad_per_m_s * beyond * dt_s,
                               -params_.integral_limit_rad, params_.integral_limit_rad);
  }
  const double clipped = std::clamp(error, -params_.error_clip_m, params_.error_clip_m);
  const double linear =
      gains_.kp_rad_per_m * clipped + integral_rad_ - gains_.kd_rad_s_per_m * z(1);
  const double compensation = friction_.angle_rad(error, z(1));
  const double u = std::clamp(linear + compensation, -limit_rad_, limit_rad_);
  observer_.predict(u - compensation);
  return u;
}

}  // namespace qbeam
