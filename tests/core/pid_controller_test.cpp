#include "qbeam/core/pid_controller.hpp"

#include <gtest/gtest.h>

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

TEST(PidController, TiltsTowardsTheSetpoint) {
  PidController pid(gains(1.0, 0.0, 0.0), 0.2, 0.35);
  EXPECT_GT(pid.update(Observation{0.0, 0.1, 0.0}, 0.1), 0.0);  // ball short: roll it to +x
  EXPECT_LT(pid.update(Observation{0.0, 0.3, 0.0}, 0.1), 0.0);
  EXPECT_DOUBLE_EQ(pid.update(Observation{0.0, 0.15, 0.0}, 0.1), 0.05);
}

TEST(PidController, DerivativeActsOnTheMeasuredVelocityOnly) {
  PidController pid(gains(0.0, 0.0, 0.5), 0.2, 0.35);
  EXPECT_DOUBLE_EQ(pid.update(Observation{0.0, 0.2, 0.1}, 0.1), -0.05);
  pid.set_setpoint(0.3);  // no derivative kick from a setpoint step
  EXPECT_DOUBLE_EQ(pid.update(Observation{0.0, 0.2, 0.0}, 0.1), 0.0);
}

TEST(PidController, IntegralIsClampedAndResets) {
  PidController pid(gains(0.0, 1.0, 0.0), 0.2, 0.35);
  double angle = 0.0;
  for (int i = 0; i < 100; ++i) {
    angle = pid.update(Observation{0.0, 0.1, 0.0}, 0.1);
  }
  EXPECT_DOUBLE_EQ(angle, 0.05);
  pid.reset();
  EXPECT_NEAR(pid.update(Observation{0.0, 0.1, 0.0}, 0.1), 0.01, 1e-15);
}

TEST(PidController, OutputIsLimited) {
  PidController pid(gains(100.0, 0.0, 0.0), 0.2, 0.35);
  EXPECT_DOUBLE_EQ(pid.update(Observation{0.0, 0.0, 0.0}, 0.1), 0.35);
}

}  // namespace
}  // namespace qbeam
