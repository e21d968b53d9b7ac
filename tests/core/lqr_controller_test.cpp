#include "qbeam/core/lqr_controller.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>

namespace qbeam {
namespace {

TEST(Lqr, ScalarRiccatiHasTheGoldenRatioSolution) {
  // x' = x + u, q = r = 1: P = (1 + √5)/2 and K = P / (1 + P), on a decoupled first state.
  LinearModel m{Eigen::Matrix3d::Zero(), Eigen::Vector3d(1.0, 0.0, 0.0)};
  m.a(0, 0) = 1.0;
  Eigen::Matrix3d q = Eigen::Matrix3d::Zero();
  q(0, 0) = 1.0;
  const Eigen::RowVector3d k = solve_discrete_lqr(m, q, 1.0);
  const double p = (1.0 + std::sqrt(5.0)) / 2.0;
  EXPECT_NEAR(k(0), p / (1.0 + p), 1e-9);
}

TEST(Lqr, DiscretisationMatchesIntegratingTheLinearModel) {
  BallBeamParams plant;
  const double period = 0.1;
  const LinearModel m = discretise_ball_beam(plant, period);
  // Integrate ż = A z + B u with small Euler steps from z = 0 under u = 1.
  const double k = 5.0 / 7.0 * plant.gravity_m_s2;
  const double c = plant.viscous_friction_per_s;
  const double tau = plant.servo_time_constant_s;
  double x = 0.0;
  double v = 0.0;
  double alpha = 0.0;
  constexpr int kSteps = 100000;
  const double h = period / kSteps;
  for (int i = 0; i < kSteps; ++i) {
    const double dx = v;
    const double dv = -c * v + k * alpha;
    const double dalpha = (1.0 - alpha) / tau;
    x += h * dx;
    v += h * dv;
    alpha += h * dalpha;
  }
  EXPECT_NEAR(m.b(0), x, 1e-6);
  EXPECT_NEAR(m.b(1), v, 1e-5);
  EXPECT_NEAR(m.b(2), alpha, 1e-5);
  EXPECT_NEAR(m.a(0, 1), (1.0 - std::exp(-c * period)) / c, 1e-9);
}

TEST(Lqr, ClosedLoopIsStableAtThePapersAndAFastPeriod) {
  for (double period : {0.3192, 0.1, 0.01}) {
    const LqrController lqr(LqrParams{}, BallBeamParams{}, period, 0.2, 0.35);
    const LinearModel m = discretise_ball_beam(BallBeamParams{}, period);
    const Eigen::Matrix4d closed =
        with_integral_state(m, period).a - with_integral_state(m, period).b * lqr.gain();
    const auto eigenvalues = closed.eigenvalues();
    for (Eigen::Index i = 0; i < 4; ++i) {
      EXPECT_LT(std::abs(eigenvalues(i)), 1.0) << "period " << period;
    }
  }
}

TEST(Lqr, PlainLqrLeavesTheIntegralOut) {
  LqrParams params;
  params.q_integral_per_m2_s2 = 0.0;
  const LqrController lqr(params, BallBeamParams{}, 0.1, 0.2, 0.35);
  EXPECT_EQ(lqr.gain()(3), 0.0);
  EXPECT_GT(lqr.gain()(0), 0.0);
}

TEST(Lqr, IntegralActionRemovesAFrictionOffset) {
  // A ball held by Coulomb friction short of the setpoint: the integral tilts the beam further
  // each period until the push breaks the friction.
  LqrController lqr(LqrParams{}, BallBeamParams{}, 0.1, 0.2, 0.35);
  const Observation stuck{0.0, 0.19, 0.0};
  const double first = lqr.update(stuck, 0.1);
  double later = first;
  for (int i = 0; i < 20; ++i) {
    later = lqr.update(stuck, 0.1);
  }
  EXPECT_GT(later, first);
}

TEST(Lqr, PushesTheBallTowardsTheSetpoint) {
  LqrController lqr(LqrParams{}, BallBeamParams{}, 0.1, 0.2, 0.35);
  EXPECT_GT(lqr.update(Observation{0.0, 0.1, 0.0}, 0.1), 0.0);
  lqr.reset();
  EXPECT_LT(lqr.update(Observation{0.0, 0.3, 0.0}, 0.1), 0.0);
}

}  // namespace
}  // namespace qbeam
