#pragma once
/// @file The paper's Figs. 5-9 drawn from an experiment's result as SVG files: line charts and
/// heat maps with the look in one stylesheet, which a person can extend or override.

#include <filesystem>
#include <string>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/identification.hpp"

namespace qbeam::daemon {

/// The stylesheet every figure embeds (classes: figure, title, axis, tick, grid, label, legend,
/// band, band-key, level, setpoint, series, s0...s5, tabular, network, pid, lqr, cell, unvisited).
[[nodiscard]] const std::string& default_figure_style();

/// Writes fig5_trials.svg (the ball in selected trials), fig6_q.svg (Q per state and action, or
/// max Q per position and velocity), fig7_policy.svg (the greedy angle per state), fig8_network.svg
/// (the network's curve over the tabular policy) and fig9_response.svg (every controller's step
/// response) into `dir`, each atomically. `extra_css` is appended to the default stylesheet, so
/// its rules win. Every figure's title names `preset` and the seed. Throws std::runtime_error
/// naming the file on failure.
void write_figures(const ExperimentResult& result, const std::string& preset,
                   const std::filesystem::path& dir, const std::string& extra_css);

/// The identification's record against the fitted model, fitted and validation rows apart, as
/// one SVG at `path` (atomically).
void write_identification_figure(const IdentRecord& record, const IdentificationResult& result,
                                 const std::filesystem::path& path);

}  // namespace qbeam::daemon
