#include "qbeam/core/simulated_rig.hpp"

#include <algorithm>
#include <cmath>

namespace qbeam {

SimulatedRig::SimulatedRig(const BallBeamParams& plant, const SensorParams& sensor,
                           std::uint64_t seed)
    : model_(plant), sensor_(sensor, plant.beam_length_m, plant.step_s, seed) {
  sensor_.reset(model_.state().position_m);
}

void SimulatedRig::place_ball(double position_m, double angle_rad) {
  BallBeamState state;
  state.position_m = position_m;
  state.angle_rad = angle_rad;
  model_.set_state(state);
  sensor_.reset(model_.state().position_m);
  servo_command_rad_ = angle_rad;
  in_flight_count_ = 0;
}

void SimulatedRig::advance(double duration_s, double command_rad) {
  const double delay_s = model_.params().command_delay_s;
  if (delay_s <= 0.0) {
    servo_command_rad_ = command_rad;
    advance_held(duration_s, command_rad);
    return;
  }
  if (in_flight_count_ == kInFlightCapacity) {
    // More commands than the ring holds are in flight: the oldest arrives now.
    servo_command_rad_ = in_flight_[in_flight_head_].command_rad;
    in_flight_head_ = (in_flight_head_ + 1) % kInFlightCapacity;
    --in_flight_count_;
  }
  in_flight_[(in_flight_head_ + in_flight_count_) % kInFlightCapacity] =
      InFlight{time_s_ + delay_s, command_rad};
  ++in_flight_count_;
  const double end_s = time_s_ + duration_s;
  while (in_flight_count_ > 0 && in_flight_[in_flight_head_].arrives_s <= end_s) {
    const InFlight next = in_flight_[in_flight_head_];
    advance_held(next.arrives_s - time_s_, servo_command_rad_);
    servo_command_rad_ = next.command_rad;
    in_flight_head_ = (in_flight_head_ + 1) % kInFlightCapacity;
    --in_flight_count_;
  }
  advance_held(end_s - time_s_, servo_command_rad_);
}

void SimulatedRig::advance_held(double duration_s, double command_rad) {
  if (duration_s <= 0.0) {
    return;
  }
  // The sensor's delay line records the ball every step_s; with no delay it needs only the end.
  if (model_.params().integrator == Integrator::kEvents && !sensor_.delayed()) {
    model_.advance_events(duration_s, command_rad);
    sensor_.sample(model_.state().position_m);
  } else {
    const int n = model_.steps_for(duration_s);
    const double h = duration_s / n;
    for (int i = 0; i < n; ++i) {
      model_.advance(h, command_rad);
      sensor_.sample(model_.state().position_m);
    }
  }
  time_s_ += duration_s;
}

Measurement SimulatedRig::measure() { return Measurement{time_s_, sensor_.read()}; }

}  // namespace qbeam
