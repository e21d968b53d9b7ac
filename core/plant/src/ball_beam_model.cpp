#include "qbeam/core/ball_beam_model.hpp"

#include <algorithm>
#include <cmath>

namespace qbeam {
namespace {

/// sin(α + d) from sin α and cos α, with d's sine and cosine by their series when |d| is as small
/// as a servo moves in one step (terms left out are below 1e-17); std::sin otherwise.
double sin_shifted(double alpha, double sin_alpha, double cos_alpha, double d) {
  if (std::abs(d) > 0.01) {
    return std::sin(alpha + d);
  }
  const double d2 = d * d;
  const double sin_d = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0));
  const double cos_d = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0));
  return sin_alpha * cos_d + cos_alpha * sin_d;
}

}  // namespace

BallBeamModel::BallBeamModel(const BallBeamParams& params) : params_(params) {
  state_.position_m = params_.beam_length_m / 2.0;
}

void BallBeamModel::set_state(const BallBeamState& state) {
  state_ = state;
  state_.position_m = std::clamp(state_.position_m, 0.0, params_.beam_length_m);
  state_.angle_rad =
      std::clamp(state_.angle_rad, -params_.angle_limit_rad, params_.angle_limit_rad);
}

double BallBeamModel::acceleration(double position_m, double velocity_m_s, double angle_rad,
                                   double angle_rate_rad_s) const {
  const double push = drive(position_m, std::sin(angle_rad), angle_rate_rad_s);
  const double mu = params_.coulomb_friction_m_s2;
  if (velocity_m_s == 0.0) {
    // At rest: breakaway friction cancels a push up to mu_s; beyond it the ball rolls (eq. M2).
    return std::abs(push) <= params_.breakaway_friction_m_s2 ? 0.0 : push - std::copysign(mu, push);
  }
  return push - params_.viscous_friction_per_s * velocity_m_s - std::copysign(mu, velocity_m_s);
}

int BallBeamModel::steps_for(double duration_s) const {
  return std::max(1, static_cast<int>(std::ceil(duration_s / params_.step_s - 1e-9)));
}

void BallBeamModel::step(double h_s, double command_rad) {
  const double limit = params_.angle_limit_rad;
  const double target = std::clamp(command_rad, -limit, limit);

  // Servo: exact first-order response over the step, then the rate limit. Within 1e-9 rad of
  // the command it is there (an exponential never arrives, and a resting servo saves two sines).
  double delta = target - state_.angle_rad;
  if (params_.servo_time_constant_s > 0.0 && std::abs(delta) > 1e-9) {
    if (h_s != servo_step_s_) {
      servo_step_s_ = h_s;
      servo_follow_ = -std::expm1(-h_s / params_.servo_time_constant_s);
    }
    delta *= servo_follow_;
  }
  const double max_delta = params_.servo_rate_limit_rad_s * h_s;
  delta = std::clamp(delta, -max_delta, max_delta);
  const double alpha0 = state_.angle_rad;
  const double rate = delta / h_s;
  // sin α at the step's start, middle and end (the angle is linear within the step): a single
  // sine while the servo rests.
  const double sin0 = std::sin(alpha0);
  double sin_mid = sin0;
  double sin1 = sin0;
  if (delta != 0.0) {
    const double cos0 = std::cos(alpha0);
    sin_mid = sin_shifted(alpha0, sin0, cos0, 0.5 * delta);
    sin1 = sin_shifted(alpha0, sin0, cos0, delta);
  }

  // Ball: RK4 with the Coulomb term's direction held from the start of the step (the direction
  // of motion, or of the push that breaks stiction), so the right-hand side is smooth.
  const double x0 = state_.position_m;
  const double v0 = state_.velocity_m_s;
  const double mu = params_.coulomb_friction_m_s2;
  double direction = 0.0;
  if (v0 != 0.0) {
    direction = std::copysign(1.0, v0);
  } else {
    const double push = drive(x0, sin0, rate);
    if (std::abs(push) <= params_.breakaway_friction_m_s2) {
      // At rest and held by friction; only the beam moves.
      state_.angle_rad = alpha0 + delta;
      state_.angle_rate_rad_s = rate;
      return;
    }
    direction = std::copysign(1.0, push);
  }
  const double half = 0.5 * h_s;
  const double a1 = moving_acceleration(x0, v0, sin0, rate, direction);
  const double v1 = v0 + half * a1;
  const double a2 = moving_acceleration(x0 + half * v0, v1, sin_mid, rate, direction);
  const double v2 = v0 + half * a2;
  const double a3 = moving_acceleration(x0 + half * v1, v2, sin_mid, rate, direction);
  const double v3 = v0 + h_s * a3;
  const double a4 = moving_acceleration(x0 + h_s * v2, v3, sin1, rate, direction);

  double x = x0 + h_s / 6.0 * (v0 + 2.0 * v1 + 2.0 * v2 + v3);
  double v = v0 + h_s / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);

  // Friction stops the ball within the step rather than reversing it; it then rests until the
  // push exceeds the breakaway friction.
  if (mu > 0.0 && v * direction <= 0.0) {
    v = 0.0;
  }
  // Inelastic end stops.
  if (x <= 0.0) {
    x = 0.0;
    v = std::max(v, 0.0);
  } else if (x >= params_.beam_length_m) {
    x = params_.beam_length_m;
    v = std::min(v, 0.0);
  }
  state_.position_m = x;
  state_.velocity_m_s = v;
  state_.angle_rad = alpha0 + delta;
  state_.angle_rate_rad_s = rate;
}

}  // namespace qbeam
