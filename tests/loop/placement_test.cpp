// The ball's placement before a trial, as its own unit: the baseline carries the ball to the
// start and waits for rest, retries, pauses, continues; a person's placement waits to be told.
#include "loop/placement.hpp"

#include <gtest/gtest.h>

#include "qbeam/core/experiment.hpp"

namespace qbeam::daemon {
namespace {

class PlacementTest : public ::testing::Test {
 protected:
  /// A 20 ms loop, so that the windows below are whole periods; built before the members that
  /// read it (the LQR is designed for this period).
  static ExperimentConfig placement_config() {
    ExperimentConfig c;
    c.learn.period_s = 0.02;
    c.learn.placement_rest_s = 0.2;     // 10 periods at rest
    c.learn.placement_timeout_s = 1.0;  // 50 periods an attempt
    c.learn.placement_attempts = 2;
    c.learn.placement_tolerance_m = 0.01;  // 1 cm
    c.learn.placement_rest_speed_m_s = 0.01;
    c.sensor.noise_m = 0.001;
    return c;
  }
  /// One period at `x_m`; the loop's period count goes on. The test plays the loop's thread.
  BallPlacement::Step at(double x_m) QBEAM_REQUIRES(rt::loop_thread) {
    const Observation obs{static_cast<double>(period_) * 0.02, x_m, 0.0};
    return placement_.update(obs, period_++);
  }

  ExperimentConfig config_ = placement_config();
  LqrController lqr_ = make_lqr(config_);
  BallPlacement placement_{config_.learn, config_.sensor.noise_m, 0.02, lqr_};
  std::uint64_t period_ = 100;
};

TEST_F(PlacementTest, TheBaselineCarriesTheBallAndTheTrialStartsOnceItRestsAtTheStart) {
  const OnThread as_loop(rt::loop_thread);
  placement_.begin(0.10, false, period_);
  EXPECT_EQ(placement_.state(), PlacementState::kPlacing);
  EXPECT_EQ(placement_.status().attempt, 1);
  EXPECT_DOUBLE_EQ(placement_.status().target_m, 0.10);
  // Far from the start: the baseline steers (towards 10 cm from 20 cm: the beam tilts).
  const BallPlacement::Step far = at(0.20);
  EXPECT_FALSE(far.placed);
  EXPECT_NE(far.angle_rad, 0.0);
  // At the start and at rest: placed after placement_rest_s (10 periods), not before.
  for (int k = 1; k < 10; ++k) {
    EXPECT_FALSE(at(0.1003).placed) << k;
  }
  const BallPlacement::Step placed = at(0.1003);
  EXPECT_TRUE(placed.placed);
  EXPECT_EQ(placed.angle_rad, 0.0);  // level for the trial's first period
  EXPECT_NEAR(placement_.status().elapsed_s, 10 * 0.02, 1e-12);  // from the first period
}

TEST_F(PlacementTest, ABallStillMovingAtTheStartDoesNotCountAsAtRest) {
  const OnThread as_loop(rt::loop_thread);
  placement_.begin(0.10, false, period_);
  // Within the tolerance but spreading 8 mm: more than 0.2 s × 1 cm/s + 4σ (6 mm).
  for (int k = 0; k < 40; ++k) {
    EXPECT_FALSE(at(k % 2 == 0 ? 0.096 : 0.104).placed) << k;
  }
}

TEST_F(PlacementTest, AnAttemptThatTimesOutIsRetriedThenPausedUntilContinued) {
  const OnThread as_loop(rt::loop_thread);
  placement_.begin(0.10, false, period_);
  for (int k = 0; k < 52; ++k) {  // the timeout is passed, not met, on the 52nd period
    (void)at(0.30);               // never arrives
  }
  EXPECT_EQ(placement_.state(), PlacementState::kPlacing);
  EXPECT_EQ(placement_.status().attempt, 2);
  for (int k = 0; k < 52; ++k) {
    (void)at(0.30);
  }
  EXPECT_EQ(placement_.state(), PlacementState::kPaused);
  // Paused: the baseline holds the ball near the start; nothing starts by itself.
  for (int k = 0; k < 100; ++k) {
    EXPECT_FALSE(at(0.1).placed);
  }
  EXPECT_TRUE(placement_.continue_requested(period_));
  EXPECT_EQ(placement_.state(), PlacementState::kPlacing);
  EXPECT_EQ(placement_.status().attempt, 1);
}

TEST_F(PlacementTest, APausedBaselineThatLetsTheBallReachAnEndStopLeavesTheBeamLevel) {
  const OnThread as_loop(rt::loop_thread);
  BallPlacement placement{config_.learn, config_.sensor.noise_m, 0.02, lqr_, 0.40};
  std::uint64_t period = 100;
  const auto at = [&](double x_m) QBEAM_REQUIRES(rt::loop_thread) {
    const Observation obs{static_cast<double>(period) * 0.02, x_m, 0.0};
    return placement.update(obs, period++);
  };
  placement.begin(0.10, false, period);
  for (int k = 0; k < 104; ++k) {
    (void)at(0.30);
  }
  ASSERT_EQ(placement.state(), PlacementState::kPaused);
  // Paused, the baseline still steers while the ball is on the beam.
  EXPECT_NE(at(0.30).angle_rad, 0.0);
  EXPECT_FALSE(placement.status().levelled);
  // It let the ball reach the 40 cm end stop: it does not hold this rig, and the beam is level
  // from then on, wherever the ball goes.
  EXPECT_EQ(at(0.395).angle_rad, 0.0);
  EXPECT_TRUE(placement.status().levelled);
  for (int k = 0; k < 50; ++k) {
    EXPECT_EQ(at(0.30).angle_rad, 0.0) << k;
  }
  EXPECT_EQ(placement.state(), PlacementState::kPaused);
  // Continued: the baseline tries again.
  EXPECT_TRUE(placement.continue_requested(period));
  EXPECT_FALSE(placement.status().levelled);
  EXPECT_NE(at(0.30).angle_rad, 0.0);
}

TEST_F(PlacementTest, APersonsPlacementWaitsLevelUntilContinued) {
  const OnThread as_loop(rt::loop_thread);
  placement_.begin(0.25, true, period_);
  EXPECT_EQ(placement_.state(), PlacementState::kWaiting);
  for (int k = 0; k < 100; ++k) {
    const BallPlacement::Step s = at(0.05);
    EXPECT_FALSE(s.placed);
    EXPECT_EQ(s.angle_rad, 0.0);  // level for the person's hand
  }
  EXPECT_NEAR(placement_.status().elapsed_s, 99 * 0.02, 1e-12);
  EXPECT_TRUE(placement_.continue_requested(period_));
  EXPECT_TRUE(at(0.05).placed);  // where the person put it
}

TEST_F(PlacementTest, ABallThePlantPlacedLeavesTheBaselineAlone) {
  const OnThread as_loop(rt::loop_thread);
  lqr_.set_setpoint(0.20);
  const double before = lqr_.update(Observation{0.0, 0.15, 0.0}, 0.02);
  lqr_.reset();
  placement_.placed_by_plant(0.07);
  EXPECT_EQ(placement_.state(), PlacementState::kNone);
  EXPECT_DOUBLE_EQ(placement_.status().target_m, 0.07);
  EXPECT_EQ(placement_.status().attempt, 0);
  // The baseline's setpoint is still 20 cm: the same observation gives the same angle.
  EXPECT_DOUBLE_EQ(lqr_.update(Observation{0.0, 0.15, 0.0}, 0.02), before);
}

TEST_F(PlacementTest, ContinueIsRefusedWithNothingToContinue) {
  const OnThread as_loop(rt::loop_thread);
  EXPECT_FALSE(placement_.continue_requested(period_));
  placement_.begin(0.10, false, period_);
  EXPECT_FALSE(placement_.continue_requested(period_));  // placing: the baseline is at it
  placement_.end();
  EXPECT_EQ(placement_.state(), PlacementState::kNone);
  EXPECT_FALSE(at(0.1).placed);
  EXPECT_EQ(at(0.1).angle_rad, 0.0);
}

}  // namespace
}  // namespace qbeam::daemon
