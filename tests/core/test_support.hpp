#pragma once
// Shared helpers for the unit tests.

#include "qbeam/core/ball_beam_model.hpp"

namespace qbeam::test {

/// The bare rolling ball: no friction, an ideal servo.
inline BallBeamParams ideal_plant() {
  BallBeamParams p;
  p.viscous_friction_per_s = 0.0;
  p.coulomb_friction_m_s2 = 0.0;
  p.breakaway_friction_m_s2 = 0.0;
  p.servo_time_constant_s = 0.0;
  p.servo_rate_limit_rad_s = 1e6;
  return p;
}

}  // namespace qbeam::test
