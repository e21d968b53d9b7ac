// The LQR a rig gets before it is identified (docs/MODEL.md, "The LQR of a rig not yet
// identified"), against the one designed from the nominal model, on rigs spread over what a bench
// rig may be. A run holds when the ball, from its start, never reaches an end stop and is in the
// goal state (±4 cm of 20 cm) for the last 10 s of 38 s. The beam turns `linkage` × the command:
// a linkage ratio not yet identified.
//   build/release/tests/bench/unidentified_baselines            the two designs, both grids
//   build/release/tests/bench/unidentified_baselines --sweep    the search that chose the design
#include <cmath>
#include <cstdio>
#include <cstring>
#include <initializer_list>
#include <string>
#include <vector>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/units.hpp"

namespace {
using namespace qbeam;

/// The rig's linkage off by `gain`: the beam turns gain × the command.
class Linkage final : public Controller {
 public:
  Linkage(Controller& inner, double gain) : inner_(inner), gain_(gain) {}
  double update(const Observation& o, double dt_s) override {
    return gain_ * inner_.update(o, dt_s);
  }
  void reset() override { inner_.reset(); }

 private:
  Controller& inner_;
  double gain_;
};

struct Grid {
  const char* name;
  std::vector<double> viscous_per_s, rolling_cm_s2, breakaway_above_cm_s2, rate_deg_s, lag_s,
      linkage, start_cm;
};

struct Tally {
  int held[2] = {0, 0};
  int runs[2] = {0, 0};
  int end_stops = 0;
};

Tally run_grid(const Grid& grid, const LqrParams& lqr_params, std::vector<std::string>* misses) {
  ExperimentConfig paper;
  apply_preset(paper, "paper");
  Tally tally;
  for (int pi = 0; pi < 2; ++pi) {
    const double period = pi == 0 ? 0.3192 : 0.02;
    for (const double c : grid.viscous_per_s) {
      for (const double mu : grid.rolling_cm_s2) {
        for (const double extra : grid.breakaway_above_cm_s2) {
          for (const double rate : grid.rate_deg_s) {
            for (const double tau : grid.lag_s) {
              for (const double gain : grid.linkage) {
                for (const double start_cm : grid.start_cm) {
                  ExperimentConfig config = paper;
                  config.plant.viscous_friction_per_s = c;
                  config.plant.coulomb_friction_m_s2 = mu * kMPerCm;
                  config.plant.breakaway_friction_m_s2 = (mu + extra) * kMPerCm;
                  config.plant.servo_rate_limit_rad_s = rate * kRadPerDeg;
                  config.plant.servo_time_constant_s = tau;
                  config.learn.period_s = period;
                  config.learn.settle_iterations = static_cast<int>(std::ceil(3.0 / period));
                  config.eval.iterations = static_cast<int>(std::ceil(38.0 / period));
                  config.eval.start_m = start_cm * kMPerCm;
                  // Designed from the nominal model: the rig is not identified.
                  LqrController lqr(lqr_params, paper.plant, paper.sensor, period,
                                    paper.learn.setpoint_m, paper.plant.angle_limit_rad);
                  Linkage linked(lqr, gain);
                  const LearningSpace space(config.learn, config.plant.beam_length_m);
                  const ControllerEvaluation e =
                      evaluate_controller(config, space, linked, "lqr", config.eval.start_m);
                  const bool held = !e.reached_end_stop && e.goal_band.settled &&
                                    e.goal_band.settling_time_s <= 28.0;
                  tally.held[pi] += held ? 1 : 0;
                  tally.runs[pi] += 1;
                  tally.end_stops += e.reached_end_stop ? 1 : 0;
                  if (!held && misses != nullptr) {
                    char line[220];  // NOLINT(cppcoreguidelines-avoid-c-arrays)
                    std::snprintf(line, sizeof line,
                                  "period %.4f s, c %.1f/s, rolling %.0f, breakaway %.0f cm/s2, "
                                  "%.0f deg/s, lag %.2f s, linkage x%.2f, from %.0f cm%s",
                                  period, c, mu, mu + extra, rate, tau, gain, start_cm,
                                  e.reached_end_stop ? ": end stop" : "");
                    misses->emplace_back(line);
                  }
                }
              }
            }
          }
        }
      }
    }
  }
  return tally;
}

void print_row(const char* design, const char* grid, const Tally& t) {
  std::printf("| %s | %s | %d/%d | %d/%d | %d |\n", design, grid, t.held[0], t.runs[0], t.held[1],
              t.runs[1], t.end_stops);
}

}  // namespace

int main(int argc, char** argv) {
  // Chosen on: the range of the commissioning bench's rigs (docs/BENCH.md).
  const Grid chosen{"chosen on",    {0.5, 2.0, 6.0},   {0.0, 10.0, 20.0}, {0.0, 15.0},
                    {150.0, 600.0}, {0.0, 0.04, 0.08}, {0.8, 1.0, 1.25},  {2.0, 10.0, 30.0, 38.0}};
  // Held out: between and beyond its points.
  const Grid held_out{"held out", {0.3, 1.0, 4.0, 8.0}, {5.0, 15.0, 30.0}, {5.0, 25.0},
                      {250.0},    {0.02, 0.06, 0.1},    {0.9, 1.1},        {5.0, 15.0, 35.0, 37.5}};
  ExperimentConfig nominal;
  apply_preset(nominal, "paper");
  if (argc > 1 && std::strcmp(argv[1], "--sweep") == 0) {
    for (const double ps : {5.0, 8.0, 12.0, 20.0}) {
      for (const double af : {0.5, 1.0, 2.0}) {
        for (const double clip : {2.0, 3.0, 5.0}) {
          for (const double c : {0.0, 0.5, 1.5}) {
            LqrParams p = nominal.lqr;
            p.position_scale_m = ps * kMPerCm;
            p.angle_scale_fraction = af;
            p.error_clip_m = clip * kMPerCm;
            p.design_viscous_friction_per_s = c;
            const Tally t = run_grid(chosen, p, nullptr);
            std::printf(
                "%d/%d %d/%d end stops %d: position_scale_cm %.0f angle_scale_fraction "
                "%.1f error_clip_cm %.0f design_viscous_friction_per_s %.1f\n",
                t.held[0], t.runs[0], t.held[1], t.runs[1], t.end_stops, ps, af, clip, c);
            std::fflush(stdout);
          }
        }
      }
    }
    return 0;
  }
  ExperimentConfig unidentified = nominal;
  apply_unidentified_rig_lqr(unidentified);
  std::printf(
      "| design | rigs | held at 0.3192 s | held at 20 ms | end stops |\n|---|---|---|---|---|\n");
  std::vector<std::string> misses_nominal;
  std::vector<std::string> misses_unidentified;
  for (const Grid* grid : {&chosen, &held_out}) {
    print_row("nominal", grid->name, run_grid(*grid, nominal.lqr, &misses_nominal));
    print_row("unidentified rig", grid->name,
              run_grid(*grid, unidentified.lqr, &misses_unidentified));
  }
  std::printf("\nunidentified rig, misses:\n");
  for (const auto& m : misses_unidentified) {
    std::printf("- %s\n", m.c_str());
  }
  std::printf("\nnominal, misses: %zu\n", misses_nominal.size());
  return 0;
}
