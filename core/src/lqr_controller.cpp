#include "qbeam/core/lqr_controller.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

namespace qbeam {
namespace {

/// exp(M) by scaling and squaring with a Taylor series (ample for a 4×4 at control periods).
Eigen::Matrix4d matrix_exponential(const Eigen::Matrix4d& m) {
  const double norm = m.lpNorm<Eigen::Infinity>();
  int squarings = 0;
  if (norm > 0.5) {
    squarings = static_cast<int>(std::ceil(std::log2(norm / 0.5)));
  }
  const Eigen::Matrix4d scaled = m / std::ldexp(1.0, squarings);
  Eigen::Matrix4d term = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d sum = Eigen::Matrix4d::Identity();
  for (int k = 1; k <= 20; ++k) {
    term = term * scaled / k;
    sum += term;
  }
  for (int i = 0; i < squarings; ++i) {
    sum = sum * sum;
  }
  return sum;
}

}  // namespace

LinearModel discretise_ball_beam(const BallBeamParams& plant, double period_s) {
  const double tau = std::max(plant.servo_time_constant_s, 1e-4);
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  m(0, 1) = 1.0;
  m(1, 1) = -plant.viscous_friction_per_s;
  m(1, 2) = 5.0 / 7.0 * plant.gravity_m_s2;
  m(2, 2) = -1.0 / tau;
  m(2, 3) = 1.0 / tau;
  // exp([[A, B], [0, 0]]·T) = [[Ad, Bd], [0, 1]]
  const Eigen::Matrix4d e = matrix_exponential(m * period_s);
  return LinearModel{e.topLeftCorner<3, 3>(), e.topRightCorner<3, 1>()};
}

Eigen::RowVector3d solve_discrete_lqr(const LinearModel& model, const Eigen::Matrix3d& q,
                                      double r) {
  const Eigen::Matrix3d& a = model.a;
  const Eigen::Vector3d& b = model.b;
  Eigen::Matrix3d p = q;
  Eigen::RowVector3d k = Eigen::RowVector3d::Zero();
  for (int i = 0; i < 100000; ++i) {
    const double s = r + b.dot(p * b);
    k = (b.transpose() * p * a) / s;
    const Eigen::Matrix3d next = q + a.transpose() * p * (a - b * k);
    const double change = (next - p).lpNorm<Eigen::Infinity>();
    p = next;
    if (change <= 1e-10 * std::max(1.0, p.lpNorm<Eigen::Infinity>())) {
      break;
    }
  }
  return k;
}

LqrController::LqrController(const LqrParams& params, const BallBeamParams& plant, double period_s,
                             double setpoint_m, double limit_rad)
    : servo_time_constant_s_(plant.servo_time_constant_s),
      setpoint_m_(setpoint_m),
      limit_rad_(limit_rad) {
  Eigen::Matrix3d q = Eigen::Matrix3d::Zero();
  q(0, 0) = params.q_position_per_m2;
  q(1, 1) = params.q_velocity_per_m2_s2;
  gain_ = solve_discrete_lqr(discretise_ball_beam(plant, period_s), q, params.r_angle_per_rad2);
}

double LqrController::update(const Observation& observation, double dt_s) {
  const Eigen::Vector3d z(observation.position_m - setpoint_m_, observation.velocity_m_s,
                          angle_estimate_rad_);
  const double u = std::clamp(-gain_.dot(z), -limit_rad_, limit_rad_);
  // Servo model: the beam approaches u with the plant's time constant over the coming period.
  const double follow =
      servo_time_constant_s_ > 0.0 ? -std::expm1(-dt_s / servo_time_constant_s_) : 1.0;
  angle_estimate_rad_ += follow * (u - angle_estimate_rad_);
  return u;
}

}  // namespace qbeam
