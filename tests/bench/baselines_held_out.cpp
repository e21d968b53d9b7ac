// The model-based PID and LQR on rigs and starts their scales were not chosen on (docs/MODEL.md,
// "Baselines from the model"): c ∈ {1, 4, 6} 1/s × rolling friction ∈ {5, 18, 32} cm/s² × servo
// lag ∈ {0.03, 0.07} s × period ∈ {0.3192, 0.02} s, from 2, 10, 30, 35 and 38 cm; the target of the
// grid (into ±1 cm and held, under 8 s at 0.3192 s, under 3 s at 20 ms). Prints a markdown table
// and each miss.
//   build/release/tests/bench/baselines_held_out
#include <cstdio>
#include <string>
#include <vector>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/pid_controller.hpp"
#include "qbeam/core/robustness.hpp"
#include "qbeam/core/units.hpp"

int main() {
  using namespace qbeam;
  ExperimentConfig paper;
  apply_preset(paper, "paper");
  int runs = 0;
  int pid_met = 0;
  int lqr_met = 0;
  std::vector<std::string> misses;
  for (const double period : {0.3192, 0.02}) {
    for (const double c : {1.0, 4.0, 6.0}) {
      for (const double mu_cm : {5.0, 18.0, 32.0}) {
        for (const double tau : {0.03, 0.07}) {
          for (const double start_cm : {2.0, 10.0, 30.0, 35.0, 38.0}) {
            const RobustnessPoint point{c, mu_cm * kMPerCm, tau, period};
            ExperimentConfig config = robustness_config(paper, point);
            config.eval.start_m = start_cm * kMPerCm;
            const LearningSpace space(config.learn, config.plant.beam_length_m);
            PidController pid = make_pid(config);
            LqrController lqr = make_lqr(config);
            ++runs;
            for (auto [controller, name, met] :
                 {std::tuple<Controller*, const char*, int*>{&pid, "pid", &pid_met},
                  std::tuple<Controller*, const char*, int*>{&lqr, "lqr", &lqr_met}}) {
              const ControllerEvaluation e =
                  evaluate_controller(config, space, *controller, name, config.eval.start_m);
              if (meets_robustness_target(e, period)) {
                ++*met;
              } else {
                char line[200];  // NOLINT(cppcoreguidelines-avoid-c-arrays)
                std::snprintf(line, sizeof line,
                              "%s: c %.0f/s, rolling %.0f cm/s2, tau %.2f s, period %.4f s, from "
                              "%.0f cm: %s %.2f s, overshoot %.1f %%",
                              name, c, mu_cm, tau, period, start_cm,
                              e.tight_band.settled ? "settled in" : "not settled",
                              e.tight_band.settling_time_s, e.tight_band.overshoot_pct);
                misses.emplace_back(line);
              }
            }
          }
        }
      }
    }
  }
  std::printf("| controller | met the target, held-out runs |\n|---|---|\n");
  std::printf("| pid | %d/%d |\n| lqr | %d/%d |\n", pid_met, runs, lqr_met, runs);
  for (const auto& m : misses) {
    std::printf("- %s\n", m.c_str());
  }
  return 0;
}
