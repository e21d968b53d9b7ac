#include "qbeam/core/lqr_controller.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>

#include "support/robustness_grid.hpp"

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
    const LqrController lqr(LqrParams{}, BallBeamParams{}, SensorParams{}, period, 0.2, 0.35);
    const LinearModel m = discretise_ball_beam(BallBeamParams{}, period);
    const Eigen::Matrix3d closed = m.a - m.b * lqr.gain();
    const auto eigenvalues = closed.eigenvalues();
    for (Eigen::Index i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs(eigenvalues(i)), 1.0) << "period " << period;
    }
    // The filter converges too: the error dynamics (I − K C) A are stable.
    Eigen::Matrix3d error = m.a - lqr.observer().gain() * m.a.row(0);
    const auto filter = error.eigenvalues();
    for (Eigen::Index i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs(filter(i)), 1.0) << "period " << period;
    }
  }
}

TEST(Lqr, BrysonsScalesSetTheStiffness) {
  // A smaller position scale is a stiffer controller (a larger position gain).
  const BallBeamParams plant;
  const Eigen::RowVector3d loose = design_lqr_gain(plant, 0.1, 0.05, 0.35);
  const Eigen::RowVector3d stiff = design_lqr_gain(plant, 0.1, 0.01, 0.35);
  EXPECT_GT(loose(0), 0.0);
  EXPECT_GT(stiff(0), loose(0));
}

TEST(Lqr, FrictionCompensationBreaksABallAwayOutsideTheBandOnly) {
  // A ball at rest 1.5 cm short of the setpoint: the compensation alone is the breakaway tilt,
  // asin(7/5 · μs / g); within the band, none; rolling away from the setpoint, none.
  BallBeamParams plant;
  plant.breakaway_friction_m_s2 = 0.4;
  plant.coulomb_friction_m_s2 = 0.25;
  const FrictionCompensation friction(plant, 0.007);
  EXPECT_NEAR(friction.angle_rad(0.015, 0.0), std::asin(1.4 * 0.4 / plant.gravity_m_s2), 1e-12);
  EXPECT_NEAR(friction.angle_rad(-0.015, 0.0), -std::asin(1.4 * 0.4 / plant.gravity_m_s2), 1e-12);
  EXPECT_NEAR(friction.angle_rad(0.015, 0.05), std::asin(1.4 * 0.25 / plant.gravity_m_s2), 1e-12);
  EXPECT_EQ(friction.angle_rad(0.015, -0.05), 0.0);
  EXPECT_EQ(friction.angle_rad(0.005, 0.0), 0.0);
}

TEST(Lqr, TheFilterFindsTheVelocityOfABallRollingAtConstantSpeed) {
  // Readings of a ball rolling at 5 cm/s on a level beam without drag: the estimate converges to
  // 5 cm/s.
  BallBeamParams plant;
  plant.viscous_friction_per_s = 0.0;
  BallObserver observer(plant, SensorParams{}, 0.02);
  double v = 0.0;
  for (int i = 0; i < 500; ++i) {
    v = observer.correct(0.05 + 0.05 * 0.02 * i)(1);
    observer.predict(0.0);
  }
  EXPECT_NEAR(v, 0.05, 0.002);
}

// Designed from each rig's model, the LQR brings the ball from 5 cm into ±1 cm of 20 cm and holds
// it, in under 8 s at the paper's period and under 3 s at 20 ms, on every point of the grid.
TEST(Lqr, SettlesOnEveryPointOfTheRobustnessGrid) {
  int points = 0;
  EXPECT_EQ(test::grid_failures(make_lqr, "lqr", points), "");
  EXPECT_EQ(points, 96);
}

TEST(Lqr, PushesTheBallTowardsTheSetpoint) {
  LqrController lqr(LqrParams{}, BallBeamParams{}, SensorParams{}, 0.1, 0.2, 0.35);
  EXPECT_GT(lqr.update(Observation{0.0, 0.1, 0.0}, 0.1), 0.0);
  lqr.reset();
  EXPECT_LT(lqr.update(Observation{0.0, 0.3, 0.0}, 0.1), 0.0);
}

}  // namespace
}  // namespace qbeam
