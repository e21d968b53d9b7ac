#include "qbeam/core/simulated_rig.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/learning_space.hpp"

namespace qbeam {
namespace {

// A servo that follows its command at once, so the beam's angle shows which command it has.
BallBeamParams stiff_servo(double command_delay_s) {
  BallBeamParams p;
  p.servo_time_constant_s = 0.0;
  p.servo_rate_limit_rad_s = 1e5 * kRadPerDeg;
  p.command_delay_s = command_delay_s;
  return p;
}

SensorParams quiet_sensor() {
  SensorParams s;
  s.noise_m = 0.0;
  s.adc_bits = 0;
  return s;
}

TEST(SimulatedRig, ACommandReachesTheServoTheCommandDelayAfterItWasWritten) {
  SimulatedRig rig(stiff_servo(0.04), quiet_sensor(), 1);
  rig.place_ball(0.2);
  rig.advance(0.03, 0.1);  // written at 0, arrives at 0.04
  EXPECT_EQ(rig.model().state().angle_rad, 0.0);
  rig.advance(0.02, 0.0);  // written at 0.03, arrives at 0.07
  EXPECT_NEAR(rig.model().state().angle_rad, 0.1, 1e-12);
  rig.advance(0.01, 0.0);
  EXPECT_NEAR(rig.model().state().angle_rad, 0.1, 1e-12);
  rig.advance(0.02, 0.0);
  EXPECT_NEAR(rig.model().state().angle_rad, 0.0, 1e-12);
}

TEST(SimulatedRig, ADelayLongerThanAPeriodKeepsSeveralCommandsInFlightInOrder) {
  SimulatedRig rig(stiff_servo(0.25), quiet_sensor(), 1);
  rig.place_ball(0.2);
  const std::array<double, 6> commands{0.01, 0.02, 0.03, 0.04, 0.05, 0.06};
  std::array<double, 6> angles{};
  for (std::size_t k = 0; k < commands.size(); ++k) {
    rig.advance(0.1, commands[k]);
    angles[k] = rig.model().state().angle_rad;
  }
  // At 0.1 k + 0.1 the servo has the command written at or before 0.1 k + 0.1 − 0.25.
  EXPECT_EQ(angles[0], 0.0);
  EXPECT_EQ(angles[1], 0.0);
  EXPECT_NEAR(angles[2], 0.01, 1e-12);
  EXPECT_NEAR(angles[3], 0.02, 1e-12);
  EXPECT_NEAR(angles[5], 0.04, 1e-12);
}

TEST(SimulatedRig, ADelayedRigIsTheUndelayedOneLater) {
  // The default plant (lag, rate limit, friction): the delayed rig at k·T is where the undelayed
  // one is when it has had the same commands, each from d later.
  constexpr double kPeriod = 0.3192;
  constexpr double kDelay = 0.1;
  BallBeamParams delayed_params;
  delayed_params.command_delay_s = kDelay;
  SimulatedRig delayed(delayed_params, quiet_sensor(), 1);
  SimulatedRig undelayed(BallBeamParams{}, quiet_sensor(), 1);
  delayed.place_ball(0.05);
  undelayed.place_ball(0.05);
  double previous = 0.0;
  for (int k = 0; k < 30; ++k) {
    const double command = (k % 7 < 3 ? 1.0 : -0.6) * 5.0 * kRadPerDeg;
    delayed.advance(kPeriod, command);
    undelayed.advance(kDelay, previous);
    undelayed.advance(kPeriod - kDelay, command);
    previous = command;
    ASSERT_NEAR(delayed.model().state().position_m, undelayed.model().state().position_m, 1e-9)
        << "period " << k;
    ASSERT_NEAR(delayed.model().state().angle_rad, undelayed.model().state().angle_rad, 1e-12);
  }
  EXPECT_GT(std::abs(delayed.model().state().position_m - 0.05), 0.01);  // the ball moved
}

TEST(SimulatedRig, PlacingTheBallDropsTheCommandsInFlight) {
  SimulatedRig rig(stiff_servo(0.2), quiet_sensor(), 1);
  rig.place_ball(0.2);
  rig.advance(0.1, 0.1);
  rig.place_ball(0.3);
  rig.advance(0.3, 0.0);
  EXPECT_EQ(rig.model().state().angle_rad, 0.0);
}

TEST(SimulatedRig, TheCommandDelayIsRefusedBeyondFifteenPeriods) {
  ExperimentConfig c;
  c.plant.command_delay_s = 0.5;
  c.learn.period_s = 0.02;
  const auto error = validate(c);
  ASSERT_TRUE(error);
  EXPECT_EQ(error->substr(0, 39), "plant.command_delay_s: 0.500000 s is mo");
  c.learn.period_s = 0.3192;
  EXPECT_FALSE(validate(c));
}

TEST(LearningSpace, TheActionGridPlacesTheTenAnglesAsNamed) {
  LearningParams p;  // 10 levels over ±20°
  const auto degrees = [&](ActionGrid grid) {
    p.action_grid = grid;
    const LearningSpace space(p, 0.4);
    std::array<double, 10> out{};
    for (int a = 0; a < space.actions(); ++a) {
      out[static_cast<std::size_t>(a)] = space.action_rad(a) / kRadPerDeg;
    }
    return out;
  };
  const auto endpoints = degrees(ActionGrid::kEndpoints);
  EXPECT_NEAR(endpoints[0], -20.0, 1e-12);
  EXPECT_NEAR(endpoints[5], 20.0 / 9.0, 1e-12);
  EXPECT_NEAR(endpoints[9], 20.0, 1e-12);
  const auto centres = degrees(ActionGrid::kCentres);
  EXPECT_NEAR(centres[0], -18.0, 1e-12);
  EXPECT_NEAR(centres[5], 2.0, 1e-12);
  EXPECT_NEAR(centres[9], 18.0, 1e-12);
  const auto with_zero = degrees(ActionGrid::kWithZero);
  EXPECT_NEAR(with_zero[0], -20.0, 1e-12);
  EXPECT_NEAR(with_zero[5], 0.0, 1e-12);
  EXPECT_NEAR(with_zero[9], 16.0, 1e-12);
}

}  // namespace
}  // namespace qbeam
