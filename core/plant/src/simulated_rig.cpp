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
}

void SimulatedRig::advance(double duration_s, double command_rad) {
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
