#pragma once
/// @file The resistive ball-position rail read by a 10-bit ADC: delay, noise, quantisation.

#include <vector>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/params.hpp"
#include "qbeam/core/random.hpp"

namespace qbeam {

// clang-format off
#define QBEAM_SENSOR_PARAMS(X) \
  X(double, noise_m, "noise_cm", "cm", kMPerCm, 0.1, 0.0, 10.0, \
    "Standard deviation of white Gaussian noise on the position reading.") \
  X(int, adc_bits, "adc_bits", "bit", 1.0, 10.0, 0.0, 16.0, \
    "ADC resolution over the beam's length (Arduino Uno: 10); 0 = no quantisation.") \
  X(double, delay_s, "delay_s", "s", 1.0, 0.0, 0.0, 1.0, \
    "Transport delay of the reading, rounded to the plant's integration step.")
// clang-format on

struct SensorParams {
  QBEAM_SENSOR_PARAMS(QBEAM_PARAM_MEMBER)
};

/// Turns true positions into readings. Sized at construction; sample() and read() are
/// real-time safe.
class SensorModel {
 public:
  SensorModel(const SensorParams& params, double beam_length_m, double plant_step_s,
              std::uint64_t seed);

  [[nodiscard]] const SensorParams& params() const { return params_; }
  /// Whether readings lag the ball (the delay line holds more than the newest position).
  [[nodiscard]] bool delayed() const { return delay_line_.size() > 1; }
  /// Records the true position after one plant step (feeds the delay line).
  void sample(double true_position_m);
  /// Fills the delay line with a resting position (after the ball is placed).
  void reset(double true_position_m);
  /// The reading now: delayed, noisy, clipped to the rail, quantised.
  [[nodiscard]] double read();
  /// Restarts the noise stream from `seed`. @note Real-time safe.
  void reseed(std::uint64_t seed) { rng_ = Rng(seed); }

 private:
  SensorParams params_;
  double beam_length_m_;
  std::vector<double> delay_line_;  ///< ring of true positions, one per plant step
  std::size_t head_ = 0;
  Rng rng_;
};

}  // namespace qbeam
