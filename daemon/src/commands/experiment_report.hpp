#pragma once
/// @file Printing and writing an experiment's results: the text report, the figures' CSVs and
/// result.json.

#include <filesystem>
#include <iosfwd>
#include <string>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/robustness.hpp"

namespace qbeam::daemon {

/// The human-readable report: trials, Q (Fig. 6), policy (Fig. 7), network curve (Fig. 8) and
/// the Table 3 analogue beside the paper's figures.
void print_report(const ExperimentResult& result, std::string_view preset, std::ostream& out);

/// Writes fig5_trials.csv, fig6_q.csv, fig7_policy.csv, fig8_network.csv, fig9_response.csv and
/// result.json into `dir` (created if missing), each atomically (temporary file, rename).
/// Throws std::runtime_error naming the file on failure.
void write_outputs(const ExperimentResult& result, const std::filesystem::path& dir);

/// The robustness table: per controller, the grid points where it met the target and its median
/// ITAE.
void print_robustness(const std::vector<RobustnessRow>& rows, std::ostream& out);
/// robustness.csv: controller,settled,points,median_itae_cm_s2.
/// robustness.csv (a row per controller) and robustness_runs.csv (a row per controller and rig).
void write_robustness(const std::vector<RobustnessRow>& rows,
                      const std::vector<RobustnessRun>& runs, const std::filesystem::path& dir);

}  // namespace qbeam::daemon
