#pragma once
/// @file Step-response metrics: the paper's Table 3 (settling time, settled position) and more.

#include <span>

namespace qbeam {

/// A closed interval of positions that counts as "settled".
struct Band {
  double lo_m = 0.0;
  double hi_m = 0.0;
  [[nodiscard]] bool contains(double x_m) const { return x_m >= lo_m && x_m <= hi_m; }
};

struct StepMetrics {
  bool settled = false;             ///< the last sample is in the band
  int settle_index = -1;            ///< first sample after which every sample stays in the band
  double settling_time_s = 0;       ///< time of that sample from the first; meaningful if settled
  double settled_position_m = 0;    ///< mean position over the final window
  double steady_state_error_m = 0;  ///< setpoint − settled position
  double overshoot_pct = 0;         ///< largest excursion past the setpoint, % of the step
  double oscillation_pp_m = 0;      ///< peak-to-peak position after settling; meaningful if settled
  double iae_m_s = 0;               ///< ∫|e| dt
  double itae_m_s2 = 0;             ///< ∫ t·|e| dt
};

/// Metrics of a sampled response from `start_m` towards `setpoint_m`. `window_s` is the final
/// stretch averaged for the settled position. Times are taken relative to the first sample.
StepMetrics step_metrics(std::span<const double> time_s, std::span<const double> position_m,
                         double start_m, double setpoint_m, Band band, double window_s);

}  // namespace qbeam
