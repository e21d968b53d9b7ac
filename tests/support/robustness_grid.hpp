#pragma once
// The robustness grid of core/robustness.hpp on the paper's setup, and what a controller did on
// a point when it missed the target: the helper of the baselines' grid tests.

#include <sstream>
#include <string>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/robustness.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::test {

/// The paper's preset on the rig of `point` (from 5 cm into ±1 cm of 20 cm, held 3 s).
inline ExperimentConfig grid_config(const RobustnessPoint& point) {
  ExperimentConfig paper;
  apply_preset(paper, "paper");
  return robustness_config(paper, point);
}

/// "" when `controller` meets the target on `point`, else what it did.
inline std::string grid_failure(const RobustnessPoint& point, Controller& controller,
                                const char* name) {
  const ExperimentConfig config = grid_config(point);
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  const ControllerEvaluation e =
      evaluate_controller(config, space, controller, name, config.eval.start_m);
  if (meets_robustness_target(e, point.period_s)) {
    return {};
  }
  const StepMetrics& m = e.tight_band;
  std::ostringstream out;
  out << name << " at c " << point.viscous_per_s << "/s, rolling " << point.rolling_m_s2 * kCmPerM
      << " cm/s2, tau " << point.servo_time_constant_s << " s, period " << point.period_s << " s: "
      << (m.settled ? "settled in " + std::to_string(m.settling_time_s) + " s" : "never settled")
      << ", overshoot " << m.overshoot_pct << " %" << (e.reached_end_stop ? ", end stop" : "");
  return out.str();
}

/// Every point's failure, a line each ("" when the controller `make` designs for each point's
/// config meets the target everywhere), and how many points there were.
template <class Make>
std::string grid_failures(Make make, const char* name, int& points) {
  std::string failures;
  points = 0;
  for (const auto& p : robustness_grid()) {
    auto controller = make(grid_config(p));
    const std::string failure = grid_failure(p, controller, name);
    failures += failure.empty() ? "" : failure + "\n";
    ++points;
  }
  return failures;
}

}  // namespace qbeam::test
