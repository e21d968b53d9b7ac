#pragma once
/// @file The robustness grid (docs/MODEL.md, "Baselines from the model"): rigs that differ from
/// the nominal one in viscous and rolling friction and servo lag, at the paper's period and at
/// 20 ms, and how many of them each controller brings into ±1 cm of the setpoint in time.

#include <string>
#include <vector>

#include "qbeam/core/experiment.hpp"

namespace qbeam {

struct RobustnessPoint {
  double viscous_per_s = 0.0;
  double rolling_m_s2 = 0.0;
  double servo_time_constant_s = 0.0;
  double period_s = 0.0;
};

/// c ∈ {0.2, 0.5, 2, 10} 1/s × μk ∈ {0, 10, 25, 40} cm/s² × τ ∈ {0.02, 0.05, 0.1} s × T ∈
/// {0.3192, 0.02} s: 96 points.
std::vector<RobustnessPoint> robustness_grid();

/// `nominal` on the rig of `point`: its friction (breakaway at least the rolling friction), servo
/// lag and period; from eval.start_cm into ±1 cm of the setpoint, held 3 s, over 38 s.
ExperimentConfig robustness_config(const ExperimentConfig& nominal, const RobustnessPoint& point);

/// 8 s at the paper's period, 3 s at 20 ms (periods under 0.1 s).
double robustness_limit_s(double period_s);

/// Whether an evaluation on a point's config meets the target: settled in the ±1 cm band, in
/// time, never at an end stop.
bool meets_robustness_target(const ControllerEvaluation& evaluation, double period_s);

struct RobustnessRow {
  std::string controller;
  int settled = 0;  ///< points where the target was met
  int points = 0;
  double median_itae_cm_s2 = 0.0;  ///< ∫ t·|e| dt over each point's run, median over the points
};

/// One controller's run on one point: where a count comes from.
struct RobustnessRun {
  std::string controller;
  RobustnessPoint point;
  bool met = false;              ///< meets_robustness_target
  bool settled = false;          ///< in the ±1 cm band and held, at any time
  double settling_time_s = 0.0;  ///< when settled
  bool end_stop = false;
  double itae_cm_s2 = 0.0;
};

/// The learned controllers of `learned` (trained on the nominal plant) and PID and LQR (designed
/// from each point's model), on every point of the grid; with `runs`, every run of them too
/// (point by point, the controllers in the table's order).
std::vector<RobustnessRow> robustness_table(const ExperimentResult& learned,
                                            std::vector<RobustnessRun>* runs = nullptr);

}  // namespace qbeam
