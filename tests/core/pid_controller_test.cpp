#include "qbeam/core/pid_controller.hpp"

#include <gtest/gtest.h>

#include "support/robustness_grid.hpp"

namespace qbeam {
namespace {

PidParams gains(double kp, double ki, double kd) {
  PidParams p;
  p.kp_rad_per_m = kp;
  p.ki_rad_per_m_s = ki;
  p.kd_rad_s_per_m = kd;
  p.integral_limit_rad = 0.05;
  return p;
}

/// A rail without friction: no compensation, so the terms are seen alone.
BallBeamParams frictionless() {
  BallBeamParams plant;
  plant.coulomb_friction_m_s2 = 0.0;
  plant.breakaway_friction_m_s2 = 0.0;
  return plant;
}

TEST(PidController, DesignedGainsFollowTheModelAndGivenOnesAreKept) {
  const PidGains designed = design_pid_gains(PidParams{}, BallBeamParams{}, 0.3192, 0.35);
  EXPECT_GT(designed.kp_rad_per_m, 0.0);
  EXPECT_GE(designed.kd_rad_s_per_m, 0.0);
  EXPECT_EQ(designed.ki_rad_per_m_s, 0.0);
  // A stiffer scale, a larger gain; a faster period, a different design.
  PidParams stiff;
  stiff.position_scale_m = 0.02;
  EXPECT_GT(design_pid_gains(stiff, BallBeamParams{}, 0.3192, 0.35).kp_rad_per_m,
            designed.kp_rad_per_m);
  EXPECT_NE(design_pid_gains(PidParams{}, BallBeamParams{}, 0.02, 0.35).kp_rad_per_m,
            designed.kp_rad_per_m);
  const PidGains given = design_pid_gains(gains(1.0, 0.5, 0.25), BallBeamParams{}, 0.3192, 0.35);
  EXPECT_EQ(given.kp_rad_per_m, 1.0);
  EXPECT_EQ(given.ki_rad_per_m_s, 0.5);
  EXPECT_EQ(given.kd_rad_s_per_m, 0.25);
}

TEST(PidController, TiltsTowardsTheSetpoint) {
  PidController pid(gains(1.0, 0.0, 0.0), frictionless(), SensorParams{}, 0.1, 0.2, 0.35);
  EXPECT_GT(pid.update(Observation{0.0, 0.1, 0.0}, 0.1), 0.0);  // ball short: roll it to +x
  pid.reset();
  EXPECT_LT(pid.update(Observation{0.0, 0.3, 0.0}, 0.1), 0.0);
  pid.reset();  // the first reading starts the filter at rest there: the P term alone
  EXPECT_DOUBLE_EQ(pid.update(Observation{0.0, 0.17, 0.0}, 0.1), 0.03);
}

TEST(PidController, ASetpointStepMovesOnlyTheProportionalTerm) {
  // Two controllers with the same readings; one's setpoint steps. The derivative acts on the
  // filter's velocity, which the setpoint does not enter: the outputs differ by Kp·Δe.
  PidController a(gains(1.0, 0.0, 0.5), frictionless(), SensorParams{}, 0.1, 0.2, 0.35);
  PidController b(gains(1.0, 0.0, 0.5), frictionless(), SensorParams{}, 0.1, 0.2, 0.35);
  for (int i = 0; i < 10; ++i) {
    const Observation reading{0.0, 0.18 + 0.001 * i, 0.0};
    EXPECT_DOUBLE_EQ(a.update(reading, 0.1), b.update(reading, 0.1));
  }
  b.set_setpoint(0.21);
  const Observation reading{0.0, 0.19, 0.0};
  EXPECT_NEAR(b.update(reading, 0.1) - a.update(reading, 0.1), 0.01, 1e-12);
}

TEST(PidController, IntegralActsBeyondTheBandIsClampedAndResets) {
  PidController pid(gains(1e-9, 1.0, 1e-9), frictionless(), SensorParams{}, 0.1, 0.2, 0.35);
  double angle = 0.0;
  for (int i = 0; i < 100; ++i) {
    angle = pid.update(Observation{0.0, 0.1, 0.0}, 0.1);
  }
  EXPECT_NEAR(angle, 0.05, 1e-6);
  pid.reset();
  // The error beyond the 0.7 cm band, one period's worth.
  EXPECT_NEAR(pid.update(Observation{0.0, 0.1, 0.0}, 0.1), (0.1 - 0.007) * 0.1, 1e-6);
}

TEST(PidController, OutputIsLimited) {
  PidController pid(gains(100.0, 0.0, 0.0), frictionless(), SensorParams{}, 0.1, 0.2, 0.35);
  EXPECT_DOUBLE_EQ(pid.update(Observation{0.0, 0.0, 0.0}, 0.1), 0.35);
}

// The same grid as the LQR's (lqr_controller_test.cpp), with the PID designed from each model.
TEST(PidController, SettlesOnEveryPointOfTheRobustnessGrid) {
  int points = 0;
  EXPECT_EQ(test::grid_failures(make_pid, "pid", points), "");
}

}  // namespace
}  // namespace qbeam
