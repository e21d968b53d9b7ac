#include "qbeam/core/ball_beam_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "test_support.hpp"

namespace qbeam {
namespace {

constexpr double kG = 9.81;

BallBeamState resting_at(double x_m, double angle_rad = 0.0) {
  BallBeamState s;
  s.position_m = x_m;
  s.angle_rad = angle_rad;
  return s;
}

void run(BallBeamModel& model, double seconds, double command_rad) {
  model.advance(seconds, command_rad);
}

/// The physics tests run on both integrators.
class BallBeamModelBoth : public ::testing::TestWithParam<Integrator> {
 protected:
  [[nodiscard]] static BallBeamParams plant(BallBeamParams params) {
    params.integrator = GetParam();
    return params;
  }
};

TEST_P(BallBeamModelBoth, FrictionlessBallAcceleratesAtFiveSeventhsGSinAlpha) {
  // A constant tilt with α̇ = 0: x(t) = x0 + ½·(5/7)·g·sin α·t², exactly (RK4 is exact for it,
  // and so is the event integrator's closed form).
  const double alpha = 3.0 * kRadPerDeg;
  BallBeamModel model(plant(test::ideal_plant()));
  model.set_state(resting_at(0.10, alpha));
  run(model, 0.5, alpha);
  const double a = 5.0 / 7.0 * kG * std::sin(alpha);
  EXPECT_NEAR(model.state().position_m, 0.10 + 0.5 * a * 0.25, 1e-12);
  EXPECT_NEAR(model.state().velocity_m_s, a * 0.5, 1e-12);
}

TEST(BallBeamModel, AccelerationMatchesTheRollingBallEquation) {
  BallBeamModel model(test::ideal_plant());
  const double alpha = -7.0 * kRadPerDeg;
  const double rate = 0.8;
  const double x = 0.31;
  const double from_pivot = x - 0.20;
  EXPECT_NEAR(model.acceleration(x, 0.05, alpha, rate),
              5.0 / 7.0 * (kG * std::sin(alpha) - from_pivot * rate * rate), 1e-12);
}

TEST_P(BallBeamModelBoth, LevelBeamKeepsARestingBallAtRest) {
  for (const auto& params : {test::ideal_plant(), BallBeamParams{}}) {
    BallBeamModel model(plant(params));
    model.set_state(resting_at(0.137));
    run(model, 10.0, 0.0);
    EXPECT_EQ(model.state().position_m, 0.137);
    EXPECT_EQ(model.state().velocity_m_s, 0.0);
  }
}

TEST_P(BallBeamModelBoth, EndStopsKeepTheBallOnTheBeam) {
  BallBeamModel model(plant(BallBeamParams{}));
  model.set_state(resting_at(0.2));
  const double limit = model.params().angle_limit_rad;
  for (int k = 0; k < 20; ++k) {
    const double command = (k % 2 == 0 ? 1.0 : -1.0) * limit;
    for (int i = 0; i < 1500; ++i) {
      model.advance(0.001, command);
      ASSERT_GE(model.state().position_m, 0.0);
      ASSERT_LE(model.state().position_m, model.params().beam_length_m);
    }
  }
}

TEST_P(BallBeamModelBoth, InelasticEndStopStopsTheBall) {
  BallBeamModel model(plant(test::ideal_plant()));
  model.set_state(resting_at(0.35, 10.0 * kRadPerDeg));
  run(model, 3.0, 10.0 * kRadPerDeg);
  EXPECT_EQ(model.state().position_m, model.params().beam_length_m);
  EXPECT_EQ(model.state().velocity_m_s, 0.0);
}

/// Kinetic (rolling) and breakaway (static) friction as the rig's tests use them.
BallBeamParams with_friction(double rolling_m_s2, double breakaway_m_s2) {
  BallBeamParams params = test::ideal_plant();
  params.coulomb_friction_m_s2 = rolling_m_s2;
  params.breakaway_friction_m_s2 = breakaway_m_s2;
  return params;
}

TEST_P(BallBeamModelBoth, BreakawayFrictionHoldsARestingBallBelowItsThreshold) {
  // (5/7)·g·sin α ≤ 0.30 m/s² for α ≤ 2.45°: held, although the rolling friction (0.225) is
  // smaller than the push.
  BallBeamModel held(plant(with_friction(0.225, 0.30)));
  held.set_state(resting_at(0.2, 2.3 * kRadPerDeg));
  run(held, 5.0, 2.3 * kRadPerDeg);
  EXPECT_EQ(held.state().position_m, 0.2);
  EXPECT_EQ(held.state().velocity_m_s, 0.0);
}

TEST_P(BallBeamModelBoth, ABallReleasedAboveBreakawayRollsAgainstTheRollingFriction) {
  BallBeamModel rolls(plant(with_friction(0.225, 0.30)));
  rolls.set_state(resting_at(0.2, 3.0 * kRadPerDeg));
  run(rolls, 0.5, 3.0 * kRadPerDeg);
  // Once it breaks away only the kinetic friction acts: x = x0 + ½(p − μk)t².
  const double net = 5.0 / 7.0 * kG * std::sin(3.0 * kRadPerDeg) - 0.225;
  EXPECT_NEAR(rolls.state().position_m, 0.2 + 0.5 * net * 0.25, 1e-9);
}

TEST_P(BallBeamModelBoth, ARollingBallDeceleratesAtTheRollingFrictionBelowBreakaway) {
  // A push between the two levels: at rest the ball stays, but rolling it only slows down at
  // μk − p, where it would otherwise have stayed still.
  const double push = 5.0 / 7.0 * kG * std::sin(2.0 * kRadPerDeg);  // 0.2445 m/s²
  BallBeamModel model(plant(with_friction(0.30, 0.35)));
  BallBeamState s = resting_at(0.1, 2.0 * kRadPerDeg);
  s.velocity_m_s = -0.1;  // rolling uphill: friction and push both decelerate it
  model.set_state(s);
  run(model, 0.1, 2.0 * kRadPerDeg);
  EXPECT_NEAR(model.state().velocity_m_s, -0.1 + (push + 0.30) * 0.1, 1e-9);
  run(model, 1.0, 2.0 * kRadPerDeg);
  // Stopped uphill, then held: 0.2445 < 0.35, so it never rolls back down.
  EXPECT_EQ(model.state().velocity_m_s, 0.0);
  const double stopped_at = model.state().position_m;
  run(model, 3.0, 2.0 * kRadPerDeg);
  EXPECT_EQ(model.state().position_m, stopped_at);
  EXPECT_NEAR(stopped_at, 0.1 - 0.01 / (2.0 * (push + 0.30)), 1e-4);
}

TEST_P(BallBeamModelBoth, CoulombFrictionStopsARollingBallOnALevelBeam) {
  BallBeamModel model(plant(with_friction(0.2, 0.2)));
  BallBeamState s = resting_at(0.1);
  s.velocity_m_s = 0.1;
  model.set_state(s);
  run(model, 2.0, 0.0);
  // v²/(2μ) = 0.01/0.4 = 2.5 cm, and it stays stopped rather than rolling back.
  EXPECT_NEAR(model.state().position_m, 0.125, 1e-4);
  EXPECT_EQ(model.state().velocity_m_s, 0.0);
}

TEST_P(BallBeamModelBoth, ViscousFrictionDecaysVelocityExponentially) {
  BallBeamParams params = test::ideal_plant();
  params.viscous_friction_per_s = 2.0;
  BallBeamModel model(plant(params));
  BallBeamState s = resting_at(0.1);
  s.velocity_m_s = 0.05;
  model.set_state(s);
  run(model, 1.0, 0.0);
  EXPECT_NEAR(model.state().velocity_m_s, 0.05 * std::exp(-2.0), 1e-9);
}

TEST_P(BallBeamModelBoth, ServoFollowsAFirstOrderLagWithinItsRateLimit) {
  BallBeamParams params = test::ideal_plant();
  params.servo_time_constant_s = 0.1;
  BallBeamModel lag(plant(params));
  lag.set_state(resting_at(0.2));
  run(lag, 0.1, 10.0 * kRadPerDeg);
  EXPECT_NEAR(lag.state().angle_rad, 10.0 * kRadPerDeg * (1.0 - std::exp(-1.0)), 1e-12);

  params.servo_time_constant_s = 0.0;
  params.servo_rate_limit_rad_s = 50.0 * kRadPerDeg;
  BallBeamModel rate(plant(params));
  rate.set_state(resting_at(0.2));
  run(rate, 0.1, 20.0 * kRadPerDeg);
  EXPECT_NEAR(rate.state().angle_rad, 5.0 * kRadPerDeg, 1e-12);
}

TEST_P(BallBeamModelBoth, CommandsBeyondTheAngleLimitAreClipped) {
  BallBeamModel model(plant(test::ideal_plant()));
  run(model, 0.01, 1.0);
  EXPECT_DOUBLE_EQ(model.state().angle_rad, model.params().angle_limit_rad);
}

TEST(BallBeamModel, StepsForCoversTheDurationWithStepsNoLongerThanTheStep) {
  BallBeamModel model(BallBeamParams{});
  EXPECT_EQ(model.steps_for(0.3192), 320);
  EXPECT_EQ(model.steps_for(0.001), 1);
  EXPECT_EQ(model.steps_for(0.05), 50);
}

INSTANTIATE_TEST_SUITE_P(Integrators, BallBeamModelBoth,
                         ::testing::Values(Integrator::kEvents, Integrator::kRk4),
                         [](const ::testing::TestParamInfo<Integrator>& param) {
                           return std::string(
                               kIntegratorNames.at(static_cast<std::size_t>(param.param)));
                         });

}  // namespace
}  // namespace qbeam
