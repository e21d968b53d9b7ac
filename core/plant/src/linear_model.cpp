#include "qbeam/core/linear_model.hpp"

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

IntegralModel with_integral_state(const LinearModel& model, double period_s) {
  IntegralModel out;
  out.a.setZero();
  out.a.topLeftCorner<3, 3>() = model.a;
  out.a(3, 0) = period_s;
  out.a(3, 3) = 1.0;
  out.b << model.b, 0.0;
  return out;
}

namespace {

template <int N>
Eigen::Matrix<double, 1, N> riccati(const Eigen::Matrix<double, N, N>& a,
                                    const Eigen::Matrix<double, N, 1>& b,
                                    const Eigen::Matrix<double, N, N>& q, double r) {
  Eigen::Matrix<double, N, N> p = q;
  Eigen::Matrix<double, 1, N> k = Eigen::Matrix<double, 1, N>::Zero();
  for (int i = 0; i < 100000; ++i) {
    const double s = r + b.dot(p * b);
    k = (b.transpose() * p * a) / s;
    const Eigen::Matrix<double, N, N> next = q + a.transpose() * p * (a - b * k);
    const double change = (next - p).template lpNorm<Eigen::Infinity>();
    p = next;
    if (change <= 1e-10 * std::max(1.0, p.template lpNorm<Eigen::Infinity>())) {
      break;
    }
  }
  return k;
}

}  // namespace

Eigen::RowVector3d solve_discrete_lqr(const LinearModel& model, const Eigen::Matrix3d& q,
                                      double r) {
  return riccati<3>(model.a, model.b, q, r);
}

Eigen::RowVector4d solve_discrete_lqr(const IntegralModel& model, const Eigen::Matrix4d& q,
                                      double r) {
  return riccati<4>(model.a, model.b, q, r);
}

}  // namespace qbeam
