#pragma once
/// @file The PID baseline, designed from the model and the period.

#include "qbeam/core/ball_observer.hpp"
#include "qbeam/core/controller.hpp"
#include "qbeam/core/params.hpp"
#include "qbeam/core/sensor_model.hpp"

namespace qbeam {

inline constexpr double kRadPerDegPerCm = kRadPerDeg / kMPerCm;

// clang-format off
#define QBEAM_PID_PARAMS(X) \
  X(double, kp_rad_per_m, "kp_deg_per_cm", "deg/cm", kRadPerDegPerCm, 0.0, 0.0, 100.0, \
    "Proportional gain: beam degrees per cm of position error; 0 = designed from the model (eq. M7).") \
  X(double, ki_rad_per_m_s, "ki_deg_per_cm_s", "deg/(cm*s)", kRadPerDegPerCm, 0.0, 0.0, 100.0, \
    "Integral gain on the error beyond friction_band_cm (a beam that is not level); 0 = none.") \
  X(double, kd_rad_s_per_m, "kd_deg_s_per_cm", "deg*s/cm", kRadPerDegPerCm, 0.0, 0.0, 100.0, \
    "Derivative gain on the Kalman filter's velocity (no kick on setpoint steps); 0 = designed from the model.") \
  X(double, integral_limit_rad, "integral_limit_deg", "deg", kRadPerDeg, 5.0, 0.0, 45.0, \
    "Largest angle the integral term may contribute (anti-windup).") \
  X(double, position_scale_m, "position_scale_cm", "cm", kMPerCm, 8.0, 0.1, 100.0, \
    "The designed gains' Bryson scale for the position error (eq. M7); smaller is stiffer.") \
  X(double, angle_scale_fraction, "angle_scale_fraction", "", 1.0, 0.6, 0.05, 10.0, \
    "The designed gains' Bryson scale for the angle, as a share of the beam's angle limit.") \
  X(double, error_clip_m, "error_clip_cm", "cm", kMPerCm, 5.0, 0.1, 200.0, \
    "Largest position error the proportional term acts on: a long step approaches at a bounded speed.") \
  X(double, friction_band_m, "friction_band_cm", "cm", kMPerCm, 0.7, 0.0, 20.0, \
    "Within this distance of the setpoint no friction compensation (eq. M5) and no integration.")
// clang-format on

struct PidParams {
  QBEAM_PID_PARAMS(QBEAM_PARAM_MEMBER)
};

struct PidGains {
  double kp_rad_per_m = 0.0;
  double ki_rad_per_m_s = 0.0;
  double kd_rad_s_per_m = 0.0;
};

/// The PD gains of eq. M7: the position and velocity gains of the LQR for the model without its
/// servo lag, with the PID's Bryson scales; a gain given in `params` (non-zero) is kept.
PidGains design_pid_gains(const PidParams& params, const BallBeamParams& plant, double period_s,
                          double limit_rad);

/// θ = Kp·clip(e) + Ki·∫e − Kd·v̂ + friction compensation, e = x_d − x̂ (a positive angle rolls the
/// ball towards +x), with x̂ and v̂ from the Kalman filter of BallObserver.
/// @note update() is real-time safe.
class PidController final : public Controller {
 public:
  PidController(const PidParams& params, const BallBeamParams& plant, const SensorParams& sensor,
                double period_s, double setpoint_m, double limit_rad);
  double update(const Observation& observation, double dt_s) override;
  void reset() override {
    integral_rad_ = 0.0;
    observer_.reset();
  }
  void set_setpoint(double setpoint_m) { setpoint_m_ = setpoint_m; }
  [[nodiscard]] const PidGains& gains() const { return gains_; }

 private:
  PidParams params_;
  PidGains gains_;
  BallObserver observer_;
  FrictionCompensation friction_;
  double setpoint_m_;
  double limit_rad_;
  double integral_rad_ = 0.0;
};

}  // namespace qbeam
