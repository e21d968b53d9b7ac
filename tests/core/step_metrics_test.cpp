#include "qbeam/core/step_metrics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace qbeam {
namespace {

struct Series {
  std::vector<double> t;
  std::vector<double> x;
};

Series series(std::vector<double> x, double dt) {
  Series s;
  s.x = std::move(x);
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    s.t.push_back(static_cast<double>(i) * dt);
  }
  return s;
}

TEST(StepMetrics, SettlingIsTheFirstSampleAfterWhichTheResponseStaysInTheBand) {
  // Enters the band at 2, leaves at 4, re-enters for good at 5.
  const Series s = series({0.0, 0.5, 0.95, 1.0, 1.2, 1.02, 0.99, 1.0, 1.0, 1.0}, 0.5);
  const StepMetrics m = step_metrics(s.t, s.x, 0.0, 1.0, Band{0.9, 1.1}, 0, 1.0);
  EXPECT_TRUE(m.settled);
  EXPECT_EQ(m.settle_index, 5);
  EXPECT_DOUBLE_EQ(m.settling_time_s, 2.5);
  EXPECT_NEAR(m.overshoot_pct, 20.0, 1e-12);
  EXPECT_NEAR(m.oscillation_pp_m, 0.03, 1e-12);
  // The mean of the held part, samples 5-9.
  EXPECT_NEAR(m.settled_position_m, 1.002, 1e-12);
  EXPECT_NEAR(m.steady_state_error_m, -0.002, 1e-12);
}

TEST(StepMetrics, EndingInTheBandIsNotSettlingUnlessTheBallHoldsThere) {
  // The end-of-run artefact: a response that cycles through the band and is in it for the last
  // two samples only. Held for 2 periods it is not settled when 3 are asked for.
  const Series s = series({0.0, 1.0, 1.5, 0.5, 1.0, 1.05, 0.95}, 1.0);
  const StepMetrics strict = step_metrics(s.t, s.x, 0.0, 1.0, Band{0.9, 1.1}, 3, 1.0);
  EXPECT_TRUE(strict.ends_in_band);
  EXPECT_FALSE(strict.settled);
  EXPECT_EQ(strict.settle_index, -1);
  // Held for 2 periods (samples 4, 5, 6) it is, from sample 4.
  const StepMetrics two = step_metrics(s.t, s.x, 0.0, 1.0, Band{0.9, 1.1}, 2, 1.0);
  EXPECT_TRUE(two.settled);
  EXPECT_EQ(two.settle_index, 4);
}

TEST(StepMetrics, TheBandIsHalfOpenLikeTheStates) {
  // [16, 24) cm: 24 cm is the next state, not the goal.
  const Series s = series({0.05, 0.24, 0.24, 0.24}, 1.0);
  EXPECT_FALSE(step_metrics(s.t, s.x, 0.05, 0.2, Band{0.16, 0.24}, 1, 1.0).ends_in_band);
  const Series low = series({0.05, 0.16, 0.16, 0.16}, 1.0);
  EXPECT_TRUE(step_metrics(low.t, low.x, 0.05, 0.2, Band{0.16, 0.24}, 2, 1.0).settled);
}

TEST(StepMetrics, NeverInTheBandAtTheEndMeansNotSettled) {
  const Series s = series({0.0, 0.2, 0.4, 0.6}, 1.0);
  const StepMetrics m = step_metrics(s.t, s.x, 0.0, 1.0, Band{0.9, 1.1}, 0, 1.0);
  EXPECT_FALSE(m.settled);
  EXPECT_EQ(m.settle_index, -1);
  EXPECT_DOUBLE_EQ(m.overshoot_pct, 0.0);
  EXPECT_NEAR(m.settled_position_m, 0.5, 1e-12);  // mean of 0.4 and 0.6
  EXPECT_NEAR(m.steady_state_error_m, 0.5, 1e-12);
}

TEST(StepMetrics, IntegralsOfAConstantErrorAreExact) {
  // e = 1 for 4 s of samples at 1 s: IAE = 4 (the last sample closes the interval), ITAE = 0+1+2+3.
  const Series s = series({0.0, 0.0, 0.0, 0.0, 0.0}, 1.0);
  const StepMetrics m = step_metrics(s.t, s.x, 0.0, 1.0, Band{0.9, 1.1}, 0, 0.0);
  EXPECT_DOUBLE_EQ(m.iae_m_s, 4.0);
  EXPECT_DOUBLE_EQ(m.itae_m_s2, 6.0);
}

TEST(StepMetrics, OvershootCountsInTheStepsDirection) {
  const Series s = series({1.0, 0.5, -0.1, 0.0}, 1.0);  // a downward step from 1 to 0
  const StepMetrics m = step_metrics(s.t, s.x, 1.0, 0.0, Band{-0.05, 0.05}, 0, 1.0);
  EXPECT_NEAR(m.overshoot_pct, 10.0, 1e-12);
  EXPECT_EQ(m.settle_index, 3);
}

TEST(StepMetrics, RefusesMismatchedSeries) {
  const std::vector<double> t{0.0, 1.0};
  const std::vector<double> x{0.0};
  EXPECT_THROW(step_metrics(t, x, 0.0, 1.0, Band{0.9, 1.1}, 0, 1.0), std::invalid_argument);
}

}  // namespace
}  // namespace qbeam
