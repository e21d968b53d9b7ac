#pragma once
/// @file Step-response metrics: the paper's Table 3 (settling time, settled position) and more.

#include <span>

namespace qbeam {

/// The positions that count as "settled": half-open, [lo, hi), as the learning states are.
struct Band {
  double lo_m = 0.0;
  double hi_m = 0.0;
  [[nodiscard]] bool contains(double x_m) const { return x_m >= lo_m && x_m < hi_m; }
};

struct StepMetrics {
  /// In the band from settle_index to the end of the run, and for at least `hold_periods`
  /// periods: the rule that ends a learning trial. A run that only ends in the band is not.
  bool settled = false;
  bool ends_in_band = false;        ///< the last sample is in the band (settled or not)
  int settle_index = -1;            ///< first sample after which every sample stays in the band;
                                    ///< meaningful if settled
  double settling_time_s = 0;       ///< time of that sample from the first; meaningful if settled
  double settled_position_m = 0;    ///< mean over the held part if settled, else the final window
  double steady_state_error_m = 0;  ///< setpoint − settled position
  double overshoot_pct = 0;         ///< largest excursion past the setpoint, % of the step
  double oscillation_pp_m = 0;      ///< peak-to-peak position after settling; meaningful if settled
  double iae_m_s = 0;               ///< ∫|e| dt
  double itae_m_s2 = 0;             ///< ∫ t·|e| dt
};

/// Metrics of a sampled response from `start_m` towards `setpoint_m`. Settled needs
/// `hold_periods` + 1 samples in the band at the end; `window_s` is the final stretch averaged
/// for the position of a run that did not settle. Times are relative to the first sample.
StepMetrics step_metrics(std::span<const double> time_s, std::span<const double> position_m,
                         double start_m, double setpoint_m, Band band, int hold_periods,
                         double window_s);

}  // namespace qbeam
