// The plant's event-locating integrator (docs/MODEL.md, "Integration").
//
// Under a held command u the servo's path is known in closed form (eq. M3): the beam ramps at
// the rate limit R while the lag asks for more, until |u − α| = Rτ, then approaches u as
// u − δ₁ e^(−t/τ), and counts as at rest once within kServoRestRad of u. The ball (eq. M2) is
// in one of three phases:
//  - held: at rest, the push within the breakaway friction (or into an end stop); only the beam
//    moves, and the instant the push breaks the ball away is located by bisection on the
//    closed-form push;
//  - rolling while the servo moves: RK4 steps on the exact servo path, each sized so that it adds
//    at most tolerance_m_s to the ball's speed; a step in which the ball stops or reaches an end
//    stop is cut at the instant it does (Hermite interpolation, then Newton on real RK4 steps);
//  - coasting while the servo rests: the ball's motion is closed form (constant drive, linear
//    damping), and so are the instants it stops or reaches an end.
#include <algorithm>
#include <cmath>
#include <limits>

#include "qbeam/core/ball_beam_model.hpp"

namespace qbeam {
namespace {

constexpr double kRollingFactor = 5.0 / 7.0;  // m / (J/r^2 + m) for a solid sphere
/// Within this of its command the servo rests: its pull on the ball is then below g·1e-9·τ².
constexpr double kServoRestRad = 1e-9;
/// Phases per advance_events call beyond which it gives up locating events and finishes the
/// call holding the ball: a guard for real-time use, never reached in the accuracy runs.
constexpr int kMaxPhases = 4096;
/// Simpson's rule's error constant: RK4 on y' = f(t) errs by h^5 f''''/2880 per step.
constexpr double kSimpson = 2880.0;

/// (1 − e^(−z))/z and (z − 1 + e^(−z))/z², by their series near 0 (no cancellation at c → 0).
double phi1(double z) {
  if (std::abs(z) < 1e-4) {
    return 1.0 - z / 2.0 * (1.0 - z / 3.0 * (1.0 - z / 4.0));
  }
  return -std::expm1(-z) / z;
}
double phi2(double z) {
  if (std::abs(z) < 1e-4) {
    return 0.5 - z / 6.0 * (1.0 - z / 4.0 * (1.0 - z / 5.0));
  }
  return (z + std::expm1(-z)) / (z * z);
}

struct Drive {
  double sin_angle = 0.0;
  double rate_rad_s = 0.0;
};

}  // namespace

/// The servo's path under a held command, from the call's start (t = 0).
struct BallBeamModel::Path {
  double target_rad = 0.0;
  double start_rad = 0.0;
  double ramp_rate_rad_s = 0.0;  ///< signed; 0 when there is no ramp
  double ramp_end_s = 0.0;       ///< the ramp runs over [0, ramp_end_s)
  double lag_delta_rad = 0.0;    ///< u − α at ramp_end_s; decays as e^(−(t − ramp_end_s)/τ)
  double tau_s = 0.0;
  double rest_s = 0.0;  ///< from here the servo rests at the target
  double sin_target = 0.0;
  double cos_target = 1.0;
  double per_tau = 0.0;  ///< 1/τ (0 without a lag)

  Path(double start, double target, double rate_limit, double tau)
      : target_rad(target),
        start_rad(start),
        tau_s(tau),
        sin_target(std::sin(target)),
        cos_target(std::cos(target)),
        per_tau(tau > 0.0 ? 1.0 / tau : 0.0) {
    const double delta = target - start;
    const double sign = delta < 0.0 ? -1.0 : 1.0;
    const double lag_span = rate_limit * tau;  // |u − α| below which the lag is slower than R
    if (std::abs(delta) <= kServoRestRad) {
      return;
    }
    if (std::abs(delta) > lag_span) {
      ramp_rate_rad_s = sign * rate_limit;
      ramp_end_s = (std::abs(delta) - lag_span) / rate_limit;
      lag_delta_rad = sign * lag_span;
    } else {
      lag_delta_rad = delta;
    }
    rest_s = ramp_end_s;
    if (tau > 0.0 && std::abs(lag_delta_rad) > kServoRestRad) {
      rest_s += tau * std::log(std::abs(lag_delta_rad) / kServoRestRad);
    } else {
      lag_delta_rad = 0.0;
    }
  }

  /// u − α at `t_s` within the approach (ramp_end_s ≤ t_s < rest_s).
  [[nodiscard]] double lag(double t_s) const {
    return lag_delta_rad * std::exp(-(t_s - ramp_end_s) / tau_s);
  }
  [[nodiscard]] double angle(double t_s) const {
    if (t_s < ramp_end_s) {
      return start_rad + ramp_rate_rad_s * t_s;
    }
    return t_s < rest_s ? target_rad - lag(t_s) : target_rad;
  }
  [[nodiscard]] double rate(double t_s) const {
    if (t_s < ramp_end_s) {
      return ramp_rate_rad_s;
    }
    return t_s < rest_s ? lag(t_s) / tau_s : 0.0;
  }
  /// The drive within the approach, `lag_rad` short of the target: sin(u − δ) from sin u and
  /// cos u, with δ's sine and cosine by their series while |δ| ≤ 0.3 (terms left out < 1e-19).
  [[nodiscard]] Drive lagged(double lag_rad) const {
    if (std::abs(lag_rad) > 0.3) {
      return {std::sin(target_rad - lag_rad), lag_rad * per_tau};
    }
    const double d2 = lag_rad * lag_rad;
    // The series' ratios 1/(2k(2k+1)) and 1/((2k−1)2k) as constant reciprocals: products,
    // not a division per term.
    const double sin_d =
        lag_rad *
        (1.0 - d2 * (1.0 / 6.0) *
                   (1.0 - d2 * (1.0 / 20.0) *
                              (1.0 - d2 * (1.0 / 42.0) *
                                         (1.0 - d2 * (1.0 / 72.0) *
                                                    (1.0 - d2 * (1.0 / 110.0) *
                                                               (1.0 - d2 * (1.0 / 156.0)))))));
    const double cos_d =
        1.0 -
        d2 * 0.5 *
            (1.0 - d2 * (1.0 / 12.0) *
                       (1.0 - d2 * (1.0 / 30.0) *
                                  (1.0 - d2 * (1.0 / 56.0) *
                                             (1.0 - d2 * (1.0 / 90.0) *
                                                        (1.0 - d2 * (1.0 / 132.0) *
                                                                   (1.0 - d2 * (1.0 / 182.0)))))));
    return {sin_target * cos_d - cos_target * sin_d, lag_rad * per_tau};
  }
  /// The drive along the ramp, also at its end (where drive() gives the next form's: without a
  /// lag the rate drops to 0 there).
  [[nodiscard]] Drive ramp(double t_s) const {
    return {std::sin(start_rad + ramp_rate_rad_s * t_s), ramp_rate_rad_s};
  }
  [[nodiscard]] Drive drive(double t_s) const {
    if (t_s < ramp_end_s) {
      return ramp(t_s);
    }
    if (t_s < rest_s) {
      return lagged(lag(t_s));
    }
    return {sin_target, 0.0};
  }
  /// The next instant after `t_s` at which the path changes form, at most `end_s`.
  [[nodiscard]] double next_break(double t_s, double end_s) const {
    if (t_s < ramp_end_s) {
      return std::min(ramp_end_s, end_s);
    }
    return t_s < rest_s ? std::min(rest_s, end_s) : end_s;
  }
};

/// A rolling ball's state.
struct BallBeamModel::Rolling {
  double x = 0.0;
  double v = 0.0;
};

namespace {

/// Simpson's bound on the fourth time derivative of the servo's pull at `t_s` (`lag` = u − α
/// there): (5/7)(g δ + 16 |r_p| δ²/τ²)/τ⁴ along the approach (the gravity term decays at 1/τ,
/// its centripetal companion at 2/τ), (5/7) g R⁴ along the ramp.
template <class P>
double servo_fourth(const P& path, double t_s, double lag, double gravity, double from_pivot_m) {
  if (t_s < path.ramp_end_s) {
    const double r2 = path.ramp_rate_rad_s * path.ramp_rate_rad_s;
    return kRollingFactor * gravity * r2 * r2;
  }
  const double lag_rad = std::abs(lag);
  const double tau2 = path.tau_s * path.tau_s;
  return kRollingFactor *
         (gravity * lag_rad + 16.0 * std::abs(from_pivot_m) * lag_rad * lag_rad / tau2) /
         (tau2 * tau2);
}

/// The largest RK4 step at `t_s` that adds at most `tolerance` to the speed: RK4 on y' = f(t)
/// errs by h⁵ f⁗/2880 per step. With `previous_s` (the bound at the previous step, along the
/// approach) two Newton steps on h⁵ = tolerance·2880/f⁗ replace the pow, which costs as much as
/// an RK4 step; the servo's smooth decay keeps the two bounds close.
template <class P>
double servo_step(const P& path, double t_s, double lag, double gravity, double from_pivot_m,
                  double tolerance, double previous_s = 0.0) {
  const double fourth = servo_fourth(path, t_s, lag, gravity, from_pivot_m);
  if (fourth <= 0.0) {
    return std::numeric_limits<double>::infinity();
  }
  const double target = tolerance * kSimpson / fourth;
  if (!(previous_s > 0.0) || !std::isfinite(previous_s) || t_s < path.ramp_end_s) {
    return std::pow(target, 0.2);
  }
  double h = previous_s;
  for (int i = 0; i < 2; ++i) {
    const double h2 = h * h;
    h = 0.8 * h + 0.2 * target / (h2 * h2);
  }
  return h;
}

/// The cubic Hermite interpolant over a step through (f0, d0) and (f1, d1): values at θ = 0 and 1
/// and derivatives with respect to θ (the time derivative times the step).
struct Hermite {
  double a, b, c, d;  ///< f(θ) = ((a θ + b) θ + c) θ + d
  Hermite(double f0, double d0, double f1, double d1)
      : a(2.0 * f0 + d0 - 2.0 * f1 + d1), b(-3.0 * f0 - 2.0 * d0 + 3.0 * f1 - d1), c(d0), d(f0) {}
  [[nodiscard]] double operator()(double s) const { return ((a * s + b) * s + c) * s + d; }

  /// The first θ in (0, 1] at which the interpolant, positive just after 0, reaches 0, or 2 if
  /// it stays positive. Its interior minima are checked too, so that a ball that stops and
  /// starts again within one step, or touches an end stop and turns back, is not missed; but not
  /// when it starts on the bound (f(0) = 0: leaving an end stop, or breaking away from rest),
  /// where a dip of the cubic below 0 is its own error, not the ball's.
  [[nodiscard]] double first_zero() const {
    // The Hermite basis keeps f within (4/27)(|d0| + |d1|) of a value between f0 and f1.
    const double f1 = a + b + c + d;
    if (std::min(d, f1) > 0.15 * (std::abs(c) + std::abs(3.0 * a + 2.0 * b + c))) {
      return 2.0;
    }
    double hi = 2.0;
    if ((*this)(1.0) <= 0.0 && (d > 0.0 || (*this)(1.0) < 0.0)) {
      hi = 1.0;
    }
    auto consider = [&](double s) {
      if (s > 0.0 && s < hi && (*this)(s) < 0.0) {
        hi = s;
      }
    };
    if (d > 0.0 && a != 0.0) {
      // Where f' = 3a θ² + 2b θ + c vanishes in (0, 1): the candidates for a minimum.
      const double disc = b * b - 3.0 * a * c;
      if (disc >= 0.0) {
        const double root = std::sqrt(disc);
        consider((-b - root) / (3.0 * a));
        consider((-b + root) / (3.0 * a));
      }
    } else if (d > 0.0 && b != 0.0) {
      consider(-c / (2.0 * b));
    }
    if (hi > 1.0) {
      return hi;
    }
    // f > 0 just after 0 (or f(0) = 0 with f rising) and f(hi) ≤ 0, with no minimum before hi
    // below 0 other than at hi: bisect for the crossing.
    double lo = 0.0;
    for (int i = 0; i < 50; ++i) {
      const double mid = 0.5 * (lo + hi);
      ((*this)(mid) > 0.0 ? lo : hi) = mid;
    }
    return hi;
  }
};

}  // namespace

void BallBeamModel::advance(double duration_s, double command_rad) {
  if (duration_s <= 0.0) {
    return;
  }
  if (params_.integrator == Integrator::kEvents) {
    advance_events(duration_s, command_rad);
    return;
  }
  const int n = steps_for(duration_s);
  const double h = duration_s / n;
  for (int i = 0; i < n; ++i) {
    step(h, command_rad);
  }
}

void BallBeamModel::advance_events(double duration_s, double command_rad) {
  if (duration_s <= 0.0) {
    return;
  }
  const double limit = params_.angle_limit_rad;
  const Path path(state_.angle_rad, std::clamp(command_rad, -limit, limit),
                  params_.servo_rate_limit_rad_s, params_.servo_time_constant_s);
  double t = 0.0;
  for (int phase = 0; t < duration_s; ++phase) {
    if (phase == kMaxPhases) {
      state_.velocity_m_s = 0.0;
      break;
    }
    const double end = path.next_break(t, duration_s);
    if (state_.velocity_m_s == 0.0) {
      const double left = hold(path, t, end);
      if (left >= end || left < 0.0) {
        t = end;
        continue;
      }
      t = left;  // breaks away here; rolls from the next phase on
    }
    t = t >= path.rest_s ? coast(path, t, duration_s) : roll(path, t, end);
  }
  state_.angle_rad = path.angle(duration_s);
  state_.angle_rate_rad_s = path.rate(duration_s);
}

// The ball at rest: returns the instant in [t_s, end_s) it breaks away (with state_.velocity
// still 0), or end_s if it stays. The servo's path has one form over [t_s, end_s).
double BallBeamModel::hold(const Path& path, double t_s, double end_s) {
  const double x = state_.position_m;
  const double from_pivot_m = x - params_.beam_length_m / 2.0;
  const double breakaway = std::max(params_.breakaway_friction_m_s2, params_.coulomb_friction_m_s2);
  const bool at_low_end = x <= 0.0;
  const bool at_high_end = x >= params_.beam_length_m;
  auto push = [&](double t) {
    const Drive d = path.drive(t);
    return drive(x, d.sin_angle, d.rate_rad_s);
  };
  // How far past the breakaway friction the push is, in a direction the ball can go (> 0:
  // it leaves).
  auto excess = [&](double p) {
    const double up = at_high_end ? -breakaway : p - breakaway;
    const double down = at_low_end ? -breakaway : -p - breakaway;
    return std::max(up, down);
  };
  if (excess(push(t_s)) > 0.0) {
    return t_s;
  }
  if (t_s >= path.rest_s) {
    return end_s;  // nothing changes any more
  }
  // Along the ramp the push is monotonic in time (α linear, α̇ constant), and along the
  // approach too while the centripetal term's slope, 2 r_p δ/τ², stays below g cos α: then only
  // the end of the form needs probing. Otherwise it is probed in steps.
  const double tau2 = path.tau_s * path.tau_s;
  const bool monotonic =
      t_s < path.ramp_end_s || 2.0 * std::abs(from_pivot_m) * std::abs(path.lag(t_s)) / tau2 <
                                   params_.gravity_m_s2 * std::cos(params_.angle_limit_rad);
  double t = t_s;
  while (t < end_s) {
    const double h = monotonic ? end_s - t
                               : std::min({end_s - t, params_.max_step_s,
                                           servo_step(path, t, path.lag(t), params_.gravity_m_s2,
                                                      from_pivot_m, params_.tolerance_m_s)});
    // At end_s the path changes form: probe just before it, where this form still holds.
    const double next = t + h >= end_s ? std::nextafter(end_s, t) : t + h;
    const double p_next = push(next);
    if (excess(p_next) > 0.0) {
      // The crossing of the side it leaves by: regula falsi (Illinois) on the push.
      const double sign = p_next > 0.0 ? 1.0 : -1.0;
      auto f = [&](double p) { return sign * p - breakaway; };
      double lo = t;
      double hi = next;
      double f_lo = f(push(lo));
      double f_hi = f(p_next);
      int side = 0;
      for (int i = 0; i < 60 && hi - lo > 1e-10; ++i) {
        double mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
        if (!(mid > lo && mid < hi)) {
          mid = 0.5 * (lo + hi);
        }
        const double f_mid = f(push(mid));
        if (f_mid > 0.0) {
          hi = mid;
          f_hi = f_mid;
          f_lo *= side == -1 ? 0.5 : 1.0;
          side = -1;
        } else {
          lo = mid;
          f_lo = f_mid;
          f_hi *= side == 1 ? 0.5 : 1.0;
          side = 1;
        }
      }
      return hi;
    }
    t = t + h;
  }
  return end_s;
}

// The ball rolls while the servo moves: RK4 steps on the exact servo path until end_s or until
// the ball stops or reaches an end stop, which is located within the step. Returns the time
// reached.
double BallBeamModel::roll(const Path& path, double t_s, double end_s) {
  const double half_length = params_.beam_length_m / 2.0;
  const double length = params_.beam_length_m;
  const double mu = params_.coulomb_friction_m_s2;
  const double c = params_.viscous_friction_per_s;
  const bool ramp = t_s < path.ramp_end_s;
  Rolling ball{state_.position_m, state_.velocity_m_s};
  Drive d0 = path.drive(t_s);
  // The Coulomb term's direction: of the motion, or of the push that breaks the ball away.
  const double direction =
      std::copysign(1.0, ball.v != 0.0 ? ball.v : drive(ball.x, d0.sin_angle, d0.rate_rad_s));
  auto accel = [&](double x, double v, const Drive& d) {
    return moving_acceleration(x, v, d.sin_angle, d.rate_rad_s, direction);
  };
  // One RK4 step from (x0, v0), a1 the acceleration at its start, given the drives at the step's
  // middle and end.
  auto rk4 = [&](double h, double x0, double v0, double a1, const Drive& mid, const Drive& end) {
    const double half = 0.5 * h;
    const double v1 = v0 + half * a1;
    const double a2 = accel(x0 + half * v0, v1, mid);
    const double v2 = v0 + half * a2;
    const double a3 = accel(x0 + half * v1, v2, mid);
    const double v3 = v0 + h * a3;
    const double a4 = accel(x0 + h * v2, v3, end);
    return Rolling{x0 + h / 6.0 * (v0 + 2.0 * v1 + 2.0 * v2 + v3),
                   v0 + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)};
  };
  // The drive in this phase's form of the path, up to and including its end.
  auto form_drive = [&](double t) { return ramp ? path.ramp(t) : path.lagged(path.lag(t)); };
  double lag = ramp ? 0.0 : path.lag(t_s);
  double h_servo = 0.0;  // the step bound at the previous step
  double t = t_s;
  double a0 = accel(ball.x, ball.v, d0);
  while (t < end_s) {
    h_servo = servo_step(path, t, lag, params_.gravity_m_s2, ball.x - half_length,
                         params_.tolerance_m_s, h_servo);
    double h = std::min({end_s - t, params_.max_step_s, h_servo});
    if (c > 0.0) {
      h = std::min(h, 0.5 / c);
    }
    Drive mid;
    Drive d1;
    double lag1 = 0.0;
    if (ramp) {
      mid = path.ramp(t + 0.5 * h);
      d1 = path.ramp(t + h);
    } else {
      const double decay = std::exp(-0.5 * h / path.tau_s);
      const double lag_mid = lag * decay;
      lag1 = lag_mid * decay;
      mid = path.lagged(lag_mid);
      d1 = path.lagged(lag1);
    }
    const Rolling next = rk4(h, ball.x, ball.v, a0, mid, d1);
    const double a1 = accel(next.x, next.v, d1);
    // Events within the step, from the Hermite interpolants of v (the ball stops: only with
    // Coulomb friction, else it turns smoothly) and of the distance to each end stop.
    double theta = 2.0;
    bool wall = false;
    double bound = 0.0;
    if (mu > 0.0) {
      theta =
          Hermite(direction * ball.v, direction * h * a0, direction * next.v, direction * h * a1)
              .first_zero();
    }
    const double low_theta = Hermite(ball.x, h * ball.v, next.x, h * next.v).first_zero();
    const double high_theta =
        Hermite(length - ball.x, -h * ball.v, length - next.x, -h * next.v).first_zero();
    if (std::min(low_theta, high_theta) < theta) {
      wall = true;
      theta = std::min(low_theta, high_theta);
      bound = low_theta < high_theta ? 0.0 : length;
    }
    if (theta > 1.0) {
      t += h;
      ball = next;
      d0 = d1;
      a0 = a1;
      lag = lag1;
      continue;
    }
    // Cut the step at the event: from the interpolant's instant, Newton on real RK4 steps.
    double h_event = theta * h;
    Rolling at;
    for (int i = 0; i < 3; ++i) {
      const Drive at_mid = form_drive(t + 0.5 * h_event);
      const Drive at_end = form_drive(t + h_event);
      at = rk4(h_event, ball.x, ball.v, a0, at_mid, at_end);
      const double residual = wall ? (at.x - bound) : at.v;
      const double slope = wall ? at.v : accel(at.x, at.v, at_end);
      if (slope == 0.0 || std::abs(residual) < 1e-13) {
        break;
      }
      h_event = std::clamp(h_event - residual / slope, 0.0, h);
    }
    t += h_event;
    state_.position_m = wall ? bound : std::clamp(at.x, 0.0, length);
    state_.velocity_m_s = 0.0;  // stopped by friction, or inelastically by the end stop
    return t;
  }
  state_.position_m = ball.x;
  state_.velocity_m_s = ball.v;
  return t;
}

// The ball rolls while the servo rests at u: ẍ = A − c ẋ with A = (5/7) g sin u − μ_k sgn(ẋ),
// so x(t) = x₀ + v₀ t φ₁(ct) + A t² φ₂(ct). Runs to end_s, or to the instant the ball stops or
// reaches an end stop. Returns the time reached.
double BallBeamModel::coast(const Path& path, double t_s, double end_s) {
  const double c = params_.viscous_friction_per_s;
  const double mu = params_.coulomb_friction_m_s2;
  const double length = params_.beam_length_m;
  const double x0 = state_.position_m;
  const double v0 = state_.velocity_m_s;
  const double push = drive(x0, path.sin_target, 0.0);
  const double direction = v0 != 0.0 ? std::copysign(1.0, v0) : std::copysign(1.0, push);
  const double a = push - direction * mu;
  auto position = [&](double t) { return x0 + v0 * t * phi1(c * t) + a * t * t * phi2(c * t); };
  auto velocity = [&](double t) { return v0 * std::exp(-c * t) + a * t * phi1(c * t); };
  // The instant the speed reaches 0, if it does: v₀ e^(−ct) = −A t φ₁(ct).
  double turn = std::numeric_limits<double>::infinity();
  if (v0 != 0.0 && a * v0 < 0.0) {
    turn = c > 0.0 ? std::log1p(-c * v0 / a) / c : -v0 / a;
  }
  const double span = end_s - t_s;
  const bool stops = mu > 0.0 && turn <= span;
  // x is monotonic on [0, turn] and on [turn, span]; find the first end stop crossed.
  auto crossing = [&](double lo, double hi) {
    const double x_hi = position(hi);
    if (x_hi >= 0.0 && x_hi <= length) {
      return std::numeric_limits<double>::infinity();
    }
    const double bound = x_hi < 0.0 ? 0.0 : length;
    const double sign = position(lo) - bound;
    for (int i = 0; i < 60 && hi - lo > 1e-13; ++i) {
      const double mid = 0.5 * (lo + hi);
      ((position(mid) - bound) * sign > 0.0 ? lo : hi) = mid;
    }
    return hi;
  };
  double hit = std::numeric_limits<double>::infinity();
  if (turn < span) {
    hit = crossing(0.0, turn);
    if (!stops && !std::isfinite(hit)) {
      hit = crossing(turn, span);
    }
  } else {
    hit = crossing(0.0, span);
  }
  if (std::isfinite(hit) && (!stops || hit < turn)) {
    state_.position_m = position(hit) < length / 2.0 ? 0.0 : length;
    state_.velocity_m_s = 0.0;
    return t_s + hit;
  }
  if (stops) {
    state_.position_m = std::clamp(position(turn), 0.0, length);
    state_.velocity_m_s = 0.0;
    return t_s + turn;
  }
  state_.position_m = position(span);
  state_.velocity_m_s = velocity(span);
  return end_s;
}

}  // namespace qbeam
