#pragma once
/// @file Discrete LQR baseline on the linearised plant.

#include <Eigen/Core>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/controller.hpp"
#include "qbeam/core/params.hpp"

namespace qbeam {

// clang-format off
#define QBEAM_LQR_PARAMS(X) \
  X(double, q_position_per_m2, "q_position_per_cm2", "1/cm^2", 1e4, 1.0, 0.0, 1e6, \
    "State weight on the position error (cost per cm² per period).") \
  X(double, q_velocity_per_m2_s2, "q_velocity_per_cm2_s2", "s^2/cm^2", 1e4, 0.0, 0.0, 1e6, \
    "State weight on the velocity.") \
  X(double, r_angle_per_rad2, "r_angle_per_deg2", "1/deg^2", 3282.806350011744, 2.0, 1e-9, 1e6, \
    "Input weight on the commanded angle (cost per deg² per period).") \
  X(double, q_integral_per_m2_s2, "q_integral_per_cm2_s2", "1/(cm^2*s^2)", 1e4, 0.1, 0.0, 1e6, \
    "State weight on the integral of the position error (integral action against friction offsets); 0 = plain LQR.") \
  X(double, integral_limit_rad, "integral_limit_deg", "deg", kRadPerDeg, 5.0, 0.0, 45.0, \
    "Largest angle the integral state may contribute (anti-windup).")
// clang-format on

struct LqrParams {
  QBEAM_LQR_PARAMS(QBEAM_PARAM_MEMBER)
};

/// The plant linearised about a level beam, state z = [x − x_d, v, α], input u = commanded α:
/// @f[ \dot z = \begin{bmatrix}0&1&0\\0&-c&\tfrac{5}{7}g\\0&0&-1/\tau\end{bmatrix} z
///      + \begin{bmatrix}0\\0\\1/\tau\end{bmatrix} u @f]
/// discretised exactly (zero-order hold) at the control period.
struct LinearModel {
  Eigen::Matrix3d a;
  Eigen::Vector3d b;
};
LinearModel discretise_ball_beam(const BallBeamParams& plant, double period_s);

/// The same with the integral of the position error ξ_{k+1} = ξ_k + T·(x_k − x_d) as a fourth
/// state (LQI), z = [x − x_d, v, α, ξ].
struct IntegralModel {
  Eigen::Matrix4d a;
  Eigen::Vector4d b;
};
IntegralModel with_integral_state(const LinearModel& model, double period_s);

/// Solves the discrete algebraic Riccati equation P = Q + AᵀP(A − BK), K = (R + BᵀPB)⁻¹BᵀPA by
/// iteration; returns the gain K (u = −K z).
Eigen::RowVector3d solve_discrete_lqr(const LinearModel& model, const Eigen::Matrix3d& q, double r);
Eigen::RowVector4d solve_discrete_lqr(const IntegralModel& model, const Eigen::Matrix4d& q,
                                      double r);

/// u = −K z with the beam angle α estimated by running the servo model on the commands, and the
/// error integral ξ (clamped to the integral limit's worth of angle) when its weight is non-zero.
/// @note update() is real-time safe.
class LqrController final : public Controller {
 public:
  LqrController(const LqrParams& params, const BallBeamParams& plant, double period_s,
                double setpoint_m, double limit_rad);
  double update(const Observation& observation, double dt_s) override;
  void reset() override {
    angle_estimate_rad_ = 0.0;
    integral_m_s_ = 0.0;
  }
  void set_setpoint(double setpoint_m) { setpoint_m_ = setpoint_m; }
  /// K over [x − x_d, v, α, ξ]; the last entry is 0 for plain LQR.
  [[nodiscard]] const Eigen::RowVector4d& gain() const { return gain_; }

 private:
  Eigen::RowVector4d gain_;
  double integral_limit_m_s_ = 0.0;
  double integral_m_s_ = 0.0;
  double servo_time_constant_s_;
  double setpoint_m_;
  double limit_rad_;
  double angle_estimate_rad_ = 0.0;
};

}  // namespace qbeam
