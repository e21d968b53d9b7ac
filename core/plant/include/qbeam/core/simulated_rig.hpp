#pragma once
/// @file The whole simulated rig: plant, servo and sensor, stepped together.

#include <array>
#include <cstddef>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/sensor_model.hpp"

namespace qbeam {

/// What a controller gets from the rig each period, SI.
struct Measurement {
  double time_s = 0.0;
  double position_m = 0.0;
};

/// The in-process rig that stands in for the hardware. Deterministic for a seed.
/// @note advance() and measure() are real-time safe.
class SimulatedRig {
 public:
  SimulatedRig(const BallBeamParams& plant, const SensorParams& sensor, std::uint64_t seed);

  /// Places the ball at rest with the beam at `angle_rad` (level by default: what a person does
  /// before a trial); commands still in flight are dropped.
  void place_ball(double position_m, double angle_rad = 0.0);
  /// Writes `command_rad` now and advances the rig by `duration_s`. With plant.command_delay_s
  /// the servo keeps its earlier command until the new one arrives, that long after it was
  /// written (possibly in a later advance).
  void advance(double duration_s, double command_rad);
  [[nodiscard]] Measurement measure();
  /// Restarts the rig's random streams (the sensor's noise) from `seed`, as at construction.
  /// @note Real-time safe.
  void reseed(std::uint64_t seed) { sensor_.reseed(seed); }

  [[nodiscard]] const BallBeamModel& model() const { return model_; }
  [[nodiscard]] double time_s() const { return time_s_; }

 private:
  /// Advances the plant and the sensor's delay line under a held command.
  void advance_held(double duration_s, double command_rad);

  /// A command on its way to the servo.
  struct InFlight {
    double arrives_s = 0.0;
    double command_rad = 0.0;
  };
  static constexpr std::size_t kInFlightCapacity = 16;

  BallBeamModel model_;
  SensorModel sensor_;
  double time_s_ = 0.0;
  double servo_command_rad_ = 0.0;                       ///< the command the servo is driving to
  std::array<InFlight, kInFlightCapacity> in_flight_{};  ///< a ring, oldest at in_flight_head_
  std::size_t in_flight_head_ = 0;
  std::size_t in_flight_count_ = 0;
};

}  // namespace qbeam
