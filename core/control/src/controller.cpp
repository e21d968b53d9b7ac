#include "qbeam/core/controller.hpp"

#include <cmath>

namespace qbeam {

Observation StateEstimator::update(const Measurement& measurement) {
  if (!primed_ || measurement.time_s <= last_.time_s) {
    last_ = Observation{measurement.time_s, measurement.position_m, 0.0};
    primed_ = true;
    return last_;
  }
  const double dt = measurement.time_s - last_.time_s;
  const double raw_velocity = (measurement.position_m - last_.position_m) / dt;
  const double gain =
      params_.velocity_filter_s > 0.0 ? -std::expm1(-dt / params_.velocity_filter_s) : 1.0;
  last_.velocity_m_s += gain * (raw_velocity - last_.velocity_m_s);
  last_.position_m = measurement.position_m;
  last_.time_s = measurement.time_s;
  return last_;
}

}  // namespace qbeam
