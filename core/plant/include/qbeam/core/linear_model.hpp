#pragma once
/// @file The ball and beam linearised about a level beam (docs/MODEL.md, eq. M3), sampled at the
/// control period, and the discrete Riccati equation the baselines are designed with.

#include <Eigen/Core>

#include "qbeam/core/ball_beam_model.hpp"

namespace qbeam {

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

}  // namespace qbeam
