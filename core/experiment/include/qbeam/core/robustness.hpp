#pragma once
/// @file The robustness grid (docs/MODEL.md, "Baselines from the model"): rigs that differ from
/// the nominal one in viscous and rolling friction and servo lag, at the paper's period and at
/// 20 ms, and how many of them each controller brings into ±1 cm of the setpoint in time.

#include <functional>
#include <string>
#include <vector>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/network_controller.hpp"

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

/// `learned`'s network as learned, driven on `point`'s rig as it knows it: on its inputs
/// (net.inputs), the observer of the nominal model at the rig's period. The table's `network` row.
NetworkController nominal_network_on_rig(const ExperimentResult& learned,
                                         const RobustnessPoint& point);

/// `learned`'s network, fitted again to its own output with net.rig_refine_refit_decay
/// (refit_network; not when 0), then refined again (net.refine_generations generations of
/// refine_network, the overshoot weighted by net.rig_refine_overshoot_per_cm) by
/// simulated trials on `point`'s model at its period, acting on that model's observer (a network
/// of two inputs gains the estimated beam angle as a third, with_extra_input): the
/// learned counterpart of a baseline designed from the rig's model, as a rig that was identified
/// (docs/MODEL.md) would have it. `index` picks the trials' random stream (the table passes the
/// point's place in the grid).
NetworkController network_refined_on_rig(const ExperimentResult& learned,
                                         const RobustnessPoint& point, int index);

/// Whether robustness_table refines `learned`'s network on every point (a `network_rig` row): only
/// where the experiment refined it, as the fine preset does.
bool refines_on_each_rig(const ExperimentResult& learned);

/// On every point of the grid, in this order: the learned controllers of `learned` (trained on the
/// nominal plant) as they are (`tabular`, `network`); PID and LQR designed from the nominal model
/// at the point's period (`pid_nominal`, `lqr_nominal`); when `learned` refines its network,
/// that network refined again on the point's model at its period and acting on that model's
/// observer (`network_rig`, net.refine_generations generations per point); PID and LQR designed
/// from the point's model (`pid`, `lqr`). With `runs`, every run of them too (point by point, the
/// controllers in the table's order); `progress(done, points)` after each point.
std::vector<RobustnessRow> robustness_table(const ExperimentResult& learned,
                                            std::vector<RobustnessRun>* runs = nullptr,
                                            const std::function<void(int, int)>& progress = {});

}  // namespace qbeam
