#pragma once
/// @file The ball-and-beam plant: a solid ball rolling without slip on a servo-driven beam.

#include <array>
#include <span>
#include <string_view>

#include "qbeam/core/params.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam {

/// How the plant is integrated in time (docs/MODEL.md, "Integration").
enum class Integrator {
  kEvents,  ///< servo in closed form; ball in closed form or adaptive RK4; events located in time
  kRk4,     ///< fixed RK4 steps of step_s, servo linear within a step, events at step ends
};
constexpr std::array<std::string_view, 2> kIntegratorNames{"events", "rk4"};
constexpr std::span<const std::string_view> choice_names(Integrator) { return kIntegratorNames; }

// clang-format off
/// Plant parameters. Friction defaults are calibrated so that the paper's protocol behaves as the
/// paper reports (see docs/MODEL.md for how).
#define QBEAM_PLANT_PARAMS(X) \
  X(double, beam_length_m, "beam_length_cm", "cm", kMPerCm, 40.0, 10.0, 200.0, \
    "Length of the ball's travel; the sensor reads 0 at one end stop and this at the other.") \
  X(double, gravity_m_s2, "gravity_m_s2", "m/s^2", 1.0, 9.81, 1.0, 20.0, \
    "Gravitational acceleration.") \
  X(double, viscous_friction_per_s, "viscous_friction_per_s", "1/s", 1.0, 4.0, 0.0, 100.0, \
    "Viscous rolling resistance c: deceleration c*v.") \
  X(double, coulomb_friction_m_s2, "coulomb_friction_cm_s2", "cm/s^2", kMPerCm, 10.0, 0.0, 1000.0, \
    "Coulomb (kinetic) rolling resistance: a constant deceleration against the motion of a rolling ball.") \
  X(double, breakaway_friction_m_s2, "breakaway_friction_cm_s2", "cm/s^2", kMPerCm, 28.0, 0.0, 1000.0, \
    "Breakaway (static) friction: a resting ball stays put while the push along the beam is at most this; at least the Coulomb friction.") \
  X(double, servo_time_constant_s, "servo_time_constant_s", "s", 1.0, 0.05, 0.0, 2.0, \
    "First-order lag of the servo and linkage from commanded to actual beam angle; 0 = none.") \
  X(double, servo_rate_limit_rad_s, "servo_rate_limit_deg_s", "deg/s", kRadPerDeg, 300.0, 1.0, 100000.0, \
    "Largest beam angular speed the servo can drive.") \
  X(double, angle_limit_rad, "angle_limit_deg", "deg", kRadPerDeg, 20.0, 1.0, 45.0, \
    "Mechanical beam angle limit, symmetric about level; commands beyond it are clipped.") \
  X(double, command_delay_s, "command_delay_s", "s", 1.0, 0.0, 0.0, 1.0, \
    "Transport delay of the command: a command reaches the servo this long after it was written (a serial round trip; the simulated rig only). At most 15 control periods.") \
  X(Integrator, integrator, "integrator", "", 1.0, 0.0, 0.0, 1.0, \
    "events (the default): the servo's path in closed form, the ball in closed form or by adaptive RK4 steps, stops, breakaways and end stops located in time (faster, and converged: docs/MODEL.md); rk4: fixed RK4 steps of step_s, each event decided at a step's end.") \
  X(double, tolerance_m_s, "tolerance_cm_s", "cm/s", kMPerCm, 1e-7, 1e-12, 1.0, \
    "events: the largest error in the ball's speed one RK4 step may add while the servo moves.") \
  X(double, max_step_s, "max_step_s", "s", 1.0, 0.05, 1e-4, 1.0, \
    "events: the longest RK4 step while the servo moves.") \
  X(double, step_s, "step_s", "s", 1.0, 0.001, 1e-5, 0.05, \
    "rk4: the largest fixed integration step. Both: the interval at which the sensor's delay line records the ball.")
// clang-format on

struct BallBeamParams {
  QBEAM_PLANT_PARAMS(QBEAM_PARAM_MEMBER)
};

/// The plant's true state, SI, position measured from the x = 0 end stop.
struct BallBeamState {
  double position_m = 0.0;
  double velocity_m_s = 0.0;
  double angle_rad = 0.0;  ///< actual beam angle; positive rolls the ball towards +x
  double angle_rate_rad_s = 0.0;
};

/// Ball on a beam, beam driven by a lagged, rate-limited servo.
///
/// Ball (solid sphere, J = 2/5 m r^2, rolling without slip), with r_p = x - L/2 the distance
/// from the pivot:
/// @f[ (J/r^2 + m)\,\ddot r_p = m g \sin\alpha - m r_p \dot\alpha^2
///     \;\Rightarrow\; \ddot x = p - c\dot x - \mu_k\,\mathrm{sgn}(\dot x),\quad
///     p = \tfrac{5}{7}(g\sin\alpha - r_p\dot\alpha^2) @f]
/// while the ball rolls; at rest (@f$\dot x = 0@f$) it stays while @f$|p| \le \mu_s@f$ and
/// breaks away with @f$\ddot x = p - \mu_k\,\mathrm{sgn}(p)@f$ otherwise (docs/MODEL.md, eq. M2).
/// Servo: @f[ \dot\alpha = \mathrm{clamp}((u - \alpha)/\tau, \pm\dot\alpha_{max}) @f], u clipped
/// to the angle limit. End stops at 0 and L are inelastic. The ball is integrated with RK4 at a
/// fixed step; the servo is advanced exactly per step and held linear within it.
/// @note step() is real-time safe.
class BallBeamModel {
 public:
  explicit BallBeamModel(const BallBeamParams& params);

  [[nodiscard]] const BallBeamParams& params() const { return params_; }
  [[nodiscard]] const BallBeamState& state() const { return state_; }
  void set_state(const BallBeamState& state);

  /// The number of equal steps, none longer than params().step_s, that cover `duration_s`.
  [[nodiscard]] int steps_for(double duration_s) const;
  /// One fixed RK4 step of `h_s` (at most params().step_s for the stated accuracy).
  void step(double h_s, double command_rad);
  /// Advances the plant by `duration_s` under a held command, by params().integrator: fixed
  /// steps (steps_for) or the event-locating integrator (advance_events).
  void advance(double duration_s, double command_rad);
  /// The event-locating integrator: the servo's path is exact (a ramp at the rate limit, then
  /// the first-order approach); the ball is integrated in closed form once the servo rests and by
  /// RK4 with the exact servo path, steps sized to params().tolerance_m_s, while it moves; the
  /// instants the ball stops, breaks away or reaches an end stop are located within the step.
  /// @note Real-time safe: no allocation, bounded work per call.
  void advance_events(double duration_s, double command_rad);

  /// The ball's acceleration for a given state (drive, friction and stiction included).
  [[nodiscard]] double acceleration(double position_m, double velocity_m_s, double angle_rad,
                                    double angle_rate_rad_s) const;

 private:
  /// Gravity and centripetal terms only: (5/7)(g sin α − r_p α̇²), given sin α (eq. M1).
  [[nodiscard]] double drive(double position_m, double sin_angle, double angle_rate_rad_s) const {
    constexpr double kRollingFactor = 5.0 / 7.0;  // m / (J/r^2 + m) for a solid sphere
    const double from_pivot_m = position_m - params_.beam_length_m / 2.0;
    return kRollingFactor *
           (params_.gravity_m_s2 * sin_angle - from_pivot_m * angle_rate_rad_s * angle_rate_rad_s);
  }
  /// Acceleration with the Coulomb term's direction given (+1, −1), so that RK4 sees a smooth
  /// right-hand side within a step; a zero crossing of the velocity ends the motion (eq. M2).
  [[nodiscard]] double moving_acceleration(double position_m, double velocity_m_s, double sin_angle,
                                           double angle_rate_rad_s, double direction) const {
    return drive(position_m, sin_angle, angle_rate_rad_s) -
           params_.viscous_friction_per_s * velocity_m_s -
           direction * params_.coulomb_friction_m_s2;
  }

  struct Path;
  struct Rolling;
  /// advance_events's phases, each from `t_s` and returning where it stopped (docs/MODEL.md).
  [[nodiscard]] double hold(const Path& path, double t_s, double end_s);
  [[nodiscard]] double roll(const Path& path, double t_s, double end_s);
  [[nodiscard]] double coast(const Path& path, double t_s, double end_s);

  BallBeamParams params_;
  BallBeamState state_;
  double servo_step_s_ = 0.0;  ///< the step servo_follow_ was computed for
  double servo_follow_ = 0.0;  ///< 1 − e^(−h/τ)
};

}  // namespace qbeam
