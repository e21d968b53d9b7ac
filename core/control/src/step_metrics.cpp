#include "qbeam/core/step_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace qbeam {

StepMetrics step_metrics(std::span<const double> time_s, std::span<const double> position_m,
                         double start_m, double setpoint_m, Band band, int hold_periods,
                         double window_s) {
  if (time_s.size() != position_m.size() || time_s.empty()) {
    throw std::invalid_argument("step_metrics needs equally long, non-empty series");
  }
  const std::size_t n = time_s.size();
  const double t0 = time_s[0];
  StepMetrics m;

  // Settling: the first sample after which the response never leaves the band.
  std::size_t first_inside = n;
  for (std::size_t i = n; i-- > 0;) {
    if (!band.contains(position_m[i])) {
      break;
    }
    first_inside = i;
  }
  m.ends_in_band = first_inside < n;
  // Held for hold_periods periods = hold_periods + 1 samples in the band.
  m.settled =
      m.ends_in_band && n - first_inside > static_cast<std::size_t>(std::max(hold_periods, 0));
  const double t_end = time_s[n - 1];
  double sum = 0.0;
  int count = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (m.settled ? i >= first_inside : time_s[i] >= t_end - window_s) {
      sum += position_m[i];
      ++count;
    }
  }
  m.settled_position_m = sum / count;
  if (m.settled) {
    m.settle_index = static_cast<int>(first_inside);
    m.settling_time_s = time_s[first_inside] - t0;
    const auto [lo, hi] =
        std::minmax_element(position_m.begin() + static_cast<long>(first_inside), position_m.end());
    m.oscillation_pp_m = *hi - *lo;
  }
  m.steady_state_error_m = setpoint_m - m.settled_position_m;

  const double step = setpoint_m - start_m;
  if (step != 0.0) {
    const double direction = std::copysign(1.0, step);
    double beyond = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      beyond = std::max(beyond, direction * (position_m[i] - setpoint_m));
    }
    m.overshoot_pct = 100.0 * beyond / std::abs(step);
  }

  for (std::size_t i = 0; i + 1 < n; ++i) {
    const double dt = time_s[i + 1] - time_s[i];
    const double error = std::abs(setpoint_m - position_m[i]);
    m.iae_m_s += error * dt;
    m.itae_m_s2 += (time_s[i] - t0) * error * dt;
  }
  return m;
}

}  // namespace qbeam
