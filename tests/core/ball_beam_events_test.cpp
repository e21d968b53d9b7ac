// The event integrator (plant.integrator = events) against closed forms and converged
// solutions, in every friction regime (docs/MODEL.md, "Integration").
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/random.hpp"
#include "test_support.hpp"

namespace qbeam {
namespace {

constexpr double kPeriodS = 0.3192;

struct Regime {
  const char* name;
  double viscous_per_s;
  double coulomb_cm_s2;
  double breakaway_cm_s2;
  double beam_length_cm = 40.0;
};

/// The regime's plant on the event integrator at its default tolerance.
BallBeamParams regime_plant(const Regime& regime) {
  BallBeamParams params;
  params.integrator = Integrator::kEvents;
  params.viscous_friction_per_s = regime.viscous_per_s;
  params.coulomb_friction_m_s2 = regime.coulomb_cm_s2 * kMPerCm;
  params.breakaway_friction_m_s2 = regime.breakaway_cm_s2 * kMPerCm;
  params.beam_length_m = regime.beam_length_cm * kMPerCm;
  return params;
}

BallBeamParams converged(BallBeamParams params) {
  params.integrator = Integrator::kEvents;
  params.tolerance_m_s = 1e-14;
  params.max_step_s = 1e-3;
  return params;
}

BallBeamParams fine_fixed_steps(BallBeamParams params) {
  params.integrator = Integrator::kRk4;
  params.step_s = 1e-5;
  return params;
}

/// The ball's position at each period's end: a random start, a random command each period
/// (uniform over ±5°, as a learner explores), the same for every integrator given the seed.
std::vector<double> positions(const BallBeamParams& params, std::uint64_t seed, int periods) {
  BallBeamModel model(params);
  Rng random(seed);
  BallBeamState start;
  start.position_m = params.beam_length_m / 2.0 + random.uniform(-0.18, 0.18);
  model.set_state(start);
  std::vector<double> out;
  for (int k = 0; k < periods; ++k) {
    model.advance(kPeriodS, random.uniform(-0.25, 0.25) * params.angle_limit_rad);
    out.push_back(model.state().position_m);
  }
  return out;
}

double largest_difference_cm(const std::vector<double>& a, const std::vector<double>& b) {
  double worst = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    worst = std::max(worst, std::abs(a[i] - b[i]) * kCmPerM);
  }
  return worst;
}

const std::vector<Regime>& damped_regimes() {
  static const std::vector<Regime> regimes{
      {"viscous only (c 4)", 4.0, 0.0, 0.0},
      {"light viscous (c 0.5)", 0.5, 0.0, 0.0},
      {"default friction, a 200 cm beam (no end stops)", 4.0, 10.0, 28.0, 200.0},
      {"rolling (breakaway = Coulomb)", 4.0, 10.0, 10.0},
      {"default (c 4, Coulomb 10, breakaway 28)", 4.0, 10.0, 28.0},
      {"sticky (c 2, Coulomb 25, breakaway 40)", 2.0, 25.0, 40.0},
      {"heavy (c 10, Coulomb 40, breakaway 40)", 10.0, 40.0, 40.0},
  };
  return regimes;
}

TEST(EventIntegrator, MatchesItsConvergedSolutionInEveryDampedRegime) {
  // 120 paper periods from 3 starts per regime. Over 20 starts (tests/bench/integrator_accuracy)
  // the default tolerance measured 1.1e-5–2.1e-5 cm with c = 2–4 1/s, and 1.3e-4 cm with c 0.5,
  // which forgets a speed error slowly: that regime is held to 2e-4 cm.
  for (const Regime& regime : damped_regimes()) {
    const BallBeamParams plant = regime_plant(regime);
    double worst = 0.0;
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      worst = std::max(worst, largest_difference_cm(positions(plant, seed, 120),
                                                    positions(converged(plant), seed, 120)));
    }
    std::printf("%-48s largest difference %.2g cm\n", regime.name, worst);
    EXPECT_LE(worst, regime.viscous_per_s < 1.0 ? 2e-4 : 1e-4) << regime.name;
  }
}

TEST(EventIntegrator, AFrictionlessBallKeepsItsSpeedErrorsAndStaysWithinAHundredthOfACentimetre) {
  // With nothing to damp it, each step's speed error stays with the ball until an end stop
  // takes its speed, so the position error grows with time: 0.0059 cm at worst over 20 runs of
  // 120 periods (docs/MODEL.md). Not within 1e-4 cm; this holds what it does reach.
  const BallBeamParams plant = regime_plant({"frictionless", 0.0, 0.0, 0.0});
  double worst = 0.0;
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    worst = std::max(worst, largest_difference_cm(positions(plant, seed, 120),
                                                  positions(converged(plant), seed, 120)));
  }
  std::printf("frictionless: largest difference %.2g cm\n", worst);
  EXPECT_LE(worst, 0.01);
}

TEST(EventIntegrator, ItsConvergedSolutionIsFineFixedStepsOneWhereTheyConverge) {
  // An independent check of the converged solution: RK4 at 0.01 ms. Where no event occurs
  // (viscous friction, no end stop reached) fixed steps converge as h², to ~1e-7 cm here; with
  // stops, breakaways and end stops each decided at a step's end they converge as h, to ~1e-4.
  const std::vector<std::pair<Regime, double>> cases{
      {{"viscous only, a 200 cm beam", 4.0, 0.0, 0.0, 200.0}, 1e-6},
      {{"default (c 4, Coulomb 10, breakaway 28)", 4.0, 10.0, 28.0}, 1e-3},
      {{"sticky (c 2, Coulomb 25, breakaway 40)", 2.0, 25.0, 40.0}, 1e-3},
  };
  for (const auto& [regime, bound_cm] : cases) {
    const BallBeamParams plant = regime_plant(regime);
    const double worst = largest_difference_cm(positions(converged(plant), 4, 40),
                                               positions(fine_fixed_steps(plant), 4, 40));
    std::printf("%-48s converged against RK4 at 0.01 ms: %.2g cm\n", regime.name, worst);
    EXPECT_LE(worst, bound_cm) << regime.name;
  }
}

TEST(EventIntegrator, StopsACoulombBallWhereTheClosedFormDoes) {
  // Level beam, c = 2 1/s, μk = μs = 0.2 m/s², v0 = 0.1 m/s: v = 0 at t* = ln(1 + c v0/μ)/c
  // = 0.347 s, x* = x0 + (c v0 − μ ln(1 + c v0/μ))/c². It then stays.
  BallBeamParams params = test::ideal_plant();
  params.integrator = Integrator::kEvents;
  params.viscous_friction_per_s = 2.0;
  params.coulomb_friction_m_s2 = 0.2;
  params.breakaway_friction_m_s2 = 0.2;
  BallBeamModel model(params);
  BallBeamState start;
  start.position_m = 0.1;
  start.velocity_m_s = 0.1;
  model.set_state(start);
  model.advance(0.3, 0.0);
  EXPECT_GT(model.state().velocity_m_s, 0.0);  // still rolling before t*
  model.advance(0.1, 0.0);
  const double c = 2.0;
  const double mu = 0.2;
  const double x_stop = 0.1 + (c * 0.1 - mu * std::log1p(c * 0.1 / mu)) / (c * c);
  EXPECT_NEAR(model.state().position_m, x_stop, 1e-12);
  EXPECT_EQ(model.state().velocity_m_s, 0.0);
  model.advance(kPeriodS, 0.0);
  EXPECT_NEAR(model.state().position_m, x_stop, 1e-12);
}

TEST(EventIntegrator, TheServoFollowsItsClosedFormPath) {
  // 20° from level at 300°/s with τ = 0.05 s: a ramp while |u − α| > Rτ = 15°, i.e. for
  // 5°/300°/s = 1/60 s, then u − 15° e^(−(t − 1/60)/τ).
  BallBeamParams params = test::ideal_plant();
  params.integrator = Integrator::kEvents;
  params.servo_time_constant_s = 0.05;
  params.servo_rate_limit_rad_s = 300.0 * kRadPerDeg;
  const double u = 20.0 * kRadPerDeg;
  for (const double t : {0.01, 0.1, 0.3192}) {
    BallBeamModel model(params);
    model.set_state(BallBeamState{0.2, 0.0, 0.0, 0.0});
    model.advance(t, u);
    const double ramp_end = 1.0 / 60.0;
    const double expected = t < ramp_end ? 300.0 * kRadPerDeg * t
                                         : u - 15.0 * kRadPerDeg * std::exp(-(t - ramp_end) / 0.05);
    EXPECT_NEAR(model.state().angle_rad, expected, 1e-12) << t;
  }
}

}  // namespace
}  // namespace qbeam
