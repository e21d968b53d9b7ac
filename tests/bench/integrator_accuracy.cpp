// How far the plant model's fixed-step RK4 is from its own converged solution, per friction
// regime: the question behind a faster integrator held to 1e-4 cm of today's 1 ms steps.
//
// For each regime, 20 runs of 120 paper periods (0.3192 s each) from a random start under a
// random sequence of commanded angles (one per period, uniform over the action range, as a
// learner's exploration) are simulated at step_s = 0.1 ms, 1 ms (today's), 2 ms and 5 ms, and
// compared with step_s = 0.01 ms at each period's end. Prints the largest position difference.
//   build/release/tests/bench/integrator_accuracy
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/random.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam {
namespace {

constexpr double kPeriodS = 0.3192;
constexpr int kPeriods = 120;
constexpr int kRuns = 20;

struct Regime {
  const char* name;
  double viscous_per_s;
  double coulomb_cm_s2;
  double breakaway_cm_s2;
  double rate_limit_deg_s = 300.0;  ///< the default; 1e5 never binds
  double beam_length_cm = 40.0;     ///< 200: the ends are never reached
};

/// Positions at each period's end, m.
std::vector<double> trajectory(BallBeamParams params, double step_s, std::uint64_t seed) {
  params.step_s = step_s;
  BallBeamModel model(params);
  Rng random(seed);
  BallBeamState start;
  start.position_m = params.beam_length_m / 2.0 + random.uniform(-0.18, 0.18);
  model.set_state(start);
  std::vector<double> out;
  out.reserve(kPeriods);
  for (int k = 0; k < kPeriods; ++k) {
    const double command = random.uniform(-params.angle_limit_rad, params.angle_limit_rad) * 0.25;
    const int n = model.steps_for(kPeriodS);
    for (int i = 0; i < n; ++i) {
      model.step(kPeriodS / n, command);
    }
    out.push_back(model.state().position_m);
  }
  return out;
}

}  // namespace
}  // namespace qbeam

int main() {
  using qbeam::BallBeamParams;
  const std::vector<qbeam::Regime> regimes{
      {"frictionless", 0.0, 0.0, 0.0},
      {"viscous only (c 4)", 4.0, 0.0, 0.0},
      {"viscous only, a rate limit that never binds", 4.0, 0.0, 0.0, 1e5},
      {"viscous only, a 200 cm beam (no end stops)", 4.0, 0.0, 0.0, 300.0, 200.0},
      {"default, a 200 cm beam (no end stops)", 4.0, 10.0, 28.0, 300.0, 200.0},
      {"rolling (c 4, Coulomb 10, breakaway = Coulomb)", 4.0, 10.0, 10.0},
      {"default (c 4, Coulomb 10, breakaway 28)", 4.0, 10.0, 28.0},
      {"sticky (c 2, Coulomb 25, breakaway 40)", 2.0, 25.0, 40.0},
  };
  const std::vector<double> steps{1e-4, 1e-3, 2e-3, 5e-3};
  std::printf(
      "| regime | max |x - x_ref| over %d runs x %d periods, cm: 0.1 ms | 1 ms (today) | 2 ms | "
      "5 ms |\n|---|---|---|---|---|\n",
      qbeam::kRuns, qbeam::kPeriods);
  for (const auto& regime : regimes) {
    BallBeamParams params;
    params.viscous_friction_per_s = regime.viscous_per_s;
    params.coulomb_friction_m_s2 = regime.coulomb_cm_s2 * 0.01;
    params.breakaway_friction_m_s2 = regime.breakaway_cm_s2 * 0.01;
    params.servo_rate_limit_rad_s = regime.rate_limit_deg_s * qbeam::kRadPerDeg;
    params.beam_length_m = regime.beam_length_cm * 0.01;
    std::vector<double> worst(steps.size(), 0.0);
    for (int run = 0; run < qbeam::kRuns; ++run) {
      const auto seed = static_cast<std::uint64_t>(run + 1);
      const auto reference = qbeam::trajectory(params, 1e-5, seed);
      for (std::size_t s = 0; s < steps.size(); ++s) {
        const auto x = qbeam::trajectory(params, steps[s], seed);
        for (int k = 0; k < qbeam::kPeriods; ++k) {
          const auto i = static_cast<std::size_t>(k);
          worst[s] = std::max(worst[s], std::abs(x[i] - reference[i]) * 100.0);
        }
      }
    }
    std::printf("| %s | %.2g | %.2g | %.2g | %.2g |\n", regime.name, worst[0], worst[1], worst[2],
                worst[3]);
  }
  return 0;
}
