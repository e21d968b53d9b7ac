#include "qbeam/core/sensor_model.hpp"

#include <algorithm>
#include <cmath>

namespace qbeam {

SensorModel::SensorModel(const SensorParams& params, double beam_length_m, double plant_step_s,
                         std::uint64_t seed)
    : params_(params), beam_length_m_(beam_length_m), rng_(seed) {
  const auto delay_steps = static_cast<std::size_t>(std::lround(params_.delay_s / plant_step_s));
  delay_line_.assign(delay_steps + 1, beam_length_m / 2.0);
}

void SensorModel::sample(double true_position_m) {
  if (++head_ == delay_line_.size()) {
    head_ = 0;
  }
  delay_line_[head_] = true_position_m;
}

void SensorModel::reset(double true_position_m) {
  std::fill(delay_line_.begin(), delay_line_.end(), true_position_m);
}

double SensorModel::read() {
  // The oldest entry is delay_steps behind the newest.
  const std::size_t oldest = head_ + 1 == delay_line_.size() ? 0 : head_ + 1;
  const double delayed = delay_line_[oldest];
  double reading = delayed;
  if (params_.noise_m > 0.0) {
    reading += params_.noise_m * rng_.normal();
  }
  reading = std::clamp(reading, 0.0, beam_length_m_);
  if (params_.adc_bits > 0) {
    const double full_scale = std::ldexp(1.0, params_.adc_bits) - 1.0;
    reading = std::round(reading / beam_length_m_ * full_scale) * beam_length_m_ / full_scale;
  }
  return reading;
}

}  // namespace qbeam
