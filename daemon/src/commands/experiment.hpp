#pragma once
/// @file `qbeamd experiment` (the paper's protocol offline) and `qbeamd simulate` (the plant model
/// open loop).

#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "qbeam/core/experiment_config.hpp"

namespace qbeam::daemon {

/// Defaults, then the preset, then the seed, then each key=value in order, then the checks
/// between keys. Throws UsageError naming the first bad one.
ExperimentConfig build_config(const std::string& preset, std::optional<std::int64_t> seed,
                              const std::vector<std::string>& assignments);

struct ExperimentOptions {
  std::string preset = "paper";
  std::optional<std::int64_t> seed;
  std::vector<std::string> assignments;
  bool json = false;
  std::string out_dir;
  std::string figure_style;  ///< a CSS file appended to the figures' stylesheet
  bool robustness = false;   ///< also every controller on the robustness grid
};
int run_experiment_command(const ExperimentOptions& options, std::ostream& out);

struct SimulateOptions {
  double x0_cm = 20.0;
  double angle_deg = 0.0;
  std::string profile;
  double seconds = 5.0;
  double dt_s = 0.01;
  bool ideal = false;
  std::optional<std::int64_t> seed;
  std::vector<std::string> assignments;
};
int run_simulate_command(const SimulateOptions& options, std::ostream& out);

}  // namespace qbeam::daemon
