// The plant's two integrators against converged solutions, per friction regime, and their cost.
//
// For each regime, 20 runs of 120 paper periods (0.3192 s each) from a random start under a
// random sequence of commanded angles (one per period, uniform over ±5°, as a learner's
// exploration). Each run is simulated by
//  - rk4 at step_s = 1 ms (the model before the event integrator) and at 0.01 ms;
//  - events (the default) at its default tolerance, and converged (tolerance 1e-12 cm/s,
//    steps of at most 1 ms).
// It prints the largest position difference at any period's end, and the time per period.
//   build/release/tests/bench/integrator_accuracy
#include <algorithm>
#include <chrono>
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

struct Run {
  std::vector<double> position_m;  ///< at each period's end
  double seconds = 0.0;            ///< wall time of the simulation
};

Run trajectory(const BallBeamParams& params, std::uint64_t seed) {
  BallBeamModel model(params);
  Rng random(seed);
  BallBeamState start;
  start.position_m = params.beam_length_m / 2.0 + random.uniform(-0.18, 0.18);
  model.set_state(start);
  std::vector<double> commands(kPeriods);
  for (auto& command : commands) {
    command = random.uniform(-params.angle_limit_rad, params.angle_limit_rad) * 0.25;
  }
  Run run;
  run.position_m.reserve(kPeriods);
  const auto begin = std::chrono::steady_clock::now();
  for (const double command : commands) {
    model.advance(kPeriodS, command);
    run.position_m.push_back(model.state().position_m);
  }
  run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
  return run;
}

BallBeamParams with(BallBeamParams p, Integrator integrator, double step_s, double tolerance_m_s,
                    double max_step_s) {
  p.integrator = integrator;
  p.step_s = step_s;
  p.tolerance_m_s = tolerance_m_s;
  p.max_step_s = max_step_s;
  return p;
}

}  // namespace
}  // namespace qbeam

int main() {
  using qbeam::BallBeamParams;
  using qbeam::Integrator;
  const std::vector<qbeam::Regime> regimes{
      {"frictionless", 0.0, 0.0, 0.0},
      {"viscous only (c 4)", 4.0, 0.0, 0.0},
      {"light viscous only (c 0.5)", 0.5, 0.0, 0.0},
      {"viscous only, a rate limit that never binds", 4.0, 0.0, 0.0, 1e5},
      {"viscous only, a 200 cm beam (no end stops)", 4.0, 0.0, 0.0, 300.0, 200.0},
      {"default, a 200 cm beam (no end stops)", 4.0, 10.0, 28.0, 300.0, 200.0},
      {"rolling (c 4, Coulomb 10, breakaway = Coulomb)", 4.0, 10.0, 10.0},
      {"default (c 4, Coulomb 10, breakaway 28)", 4.0, 10.0, 28.0},
      {"sticky (c 2, Coulomb 25, breakaway 40)", 2.0, 25.0, 40.0},
  };
  const BallBeamParams defaults;
  std::printf(
      "| regime | events − converged, cm | rk4 1 ms − converged | rk4 0.01 ms − converged | "
      "events µs/period | rk4 1 ms µs/period | speed-up |\n|---|---|---|---|---|---|---|\n");
  for (const auto& regime : regimes) {
    BallBeamParams params;
    params.viscous_friction_per_s = regime.viscous_per_s;
    params.coulomb_friction_m_s2 = regime.coulomb_cm_s2 * 0.01;
    params.breakaway_friction_m_s2 = regime.breakaway_cm_s2 * 0.01;
    params.servo_rate_limit_rad_s = regime.rate_limit_deg_s * qbeam::kRadPerDeg;
    params.beam_length_m = regime.beam_length_cm * 0.01;
    const auto events = qbeam::with(params, Integrator::kEvents, defaults.step_s,
                                    defaults.tolerance_m_s, defaults.max_step_s);
    const auto converged = qbeam::with(params, Integrator::kEvents, defaults.step_s, 1e-14, 1e-3);
    const auto rk4 = qbeam::with(params, Integrator::kRk4, 1e-3, 0.0, 0.0);
    const auto rk4_fine = qbeam::with(params, Integrator::kRk4, 1e-5, 0.0, 0.0);
    double worst_events = 0.0;
    double worst_rk4 = 0.0;
    double worst_rk4_fine = 0.0;
    double events_s = 0.0;
    double rk4_s = 0.0;
    for (int run = 0; run < qbeam::kRuns; ++run) {
      const auto seed = static_cast<std::uint64_t>(run + 1);
      const auto reference = qbeam::trajectory(converged, seed);
      const auto a = qbeam::trajectory(events, seed);
      const auto b = qbeam::trajectory(rk4, seed);
      const auto f = qbeam::trajectory(rk4_fine, seed);
      events_s += a.seconds;
      rk4_s += b.seconds;
      for (std::size_t k = 0; k < reference.position_m.size(); ++k) {
        const double x = reference.position_m[k];
        worst_events = std::max(worst_events, std::abs(a.position_m[k] - x) * 100.0);
        worst_rk4 = std::max(worst_rk4, std::abs(b.position_m[k] - x) * 100.0);
        worst_rk4_fine = std::max(worst_rk4_fine, std::abs(f.position_m[k] - x) * 100.0);
      }
    }
    const double periods = static_cast<double>(qbeam::kRuns) * qbeam::kPeriods;
    std::printf("| %s | %.2g | %.2g | %.2g | %.2f | %.2f | %.1f× |\n", regime.name, worst_events,
                worst_rk4, worst_rk4_fine, events_s / periods * 1e6, rk4_s / periods * 1e6,
                rk4_s / events_s);
  }
  return 0;
}
