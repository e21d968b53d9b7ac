#include "qbeam/core/lqr_controller.hpp"

#include <algorithm>
#include <cmath>

namespace qbeam {

Eigen::RowVector3d design_lqr_gain(const BallBeamParams& plant, double period_s,
                                   double position_scale_m, double angle_scale_rad) {
  // Bryson's rule as continuous-time costs, each period's share T of them: ∫ (e/e_s)² + (u/u_s)²
  // dt.
  Eigen::Matrix3d q = Eigen::Matrix3d::Zero();
  q(0, 0) = period_s / (position_scale_m * position_scale_m);
  return solve_discrete_lqr(discretise_ball_beam(plant, period_s), q,
                            period_s / (angle_scale_rad * angle_scale_rad));
}

namespace {

/// The model the LQR is designed from: the plant's, with the design's viscous friction if set.
BallBeamParams design_model(const LqrParams& params, BallBeamParams plant) {
  if (params.design_viscous_friction_per_s > 0.0) {
    plant.viscous_friction_per_s = params.design_viscous_friction_per_s;
  }
  return plant;
}

}  // namespace

LqrController::LqrController(const LqrParams& params, const BallBeamParams& plant,
                             const SensorParams& sensor, double period_s, double setpoint_m,
                             double limit_rad)
    : LqrController(params, design_model(params, plant), sensor, period_s, setpoint_m, limit_rad,
                    Designed{}) {}

LqrController::LqrController(const LqrParams& params, const BallBeamParams& model,
                             const SensorParams& sensor, double period_s, double setpoint_m,
                             double limit_rad, Designed /*tag*/)
    : gain_(design_lqr_gain(model, period_s, params.position_scale_m,
                            params.angle_scale_fraction * limit_rad)),
      observer_(model, sensor, period_s),
      friction_(model, params.friction_band_m),
      error_clip_m_(params.error_clip_m),
      setpoint_m_(setpoint_m),
      limit_rad_(limit_rad) {}

double LqrController::update(const Observation& observation, double /*dt_s*/) {
  const Eigen::Vector3d& z = observer_.correct(observation.position_m);
  const double error = std::clamp(z(0) - setpoint_m_, -error_clip_m_, error_clip_m_);
  const double linear = -(gain_(0) * error + gain_(1) * z(1) + gain_(2) * z(2));
  const double compensation = friction_.angle_rad(setpoint_m_ - z(0), z(1));
  const double u = std::clamp(linear + compensation, -limit_rad_, limit_rad_);
  // The compensation cancels friction, which the linear model lacks: it predicts with the rest.
  observer_.predict(u - compensation);
  return u;
}

}  // namespace qbeam
