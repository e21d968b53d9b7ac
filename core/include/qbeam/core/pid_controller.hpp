#pragma once
/// @file PID baseline: derivative on the filtered measurement, clamped integrator.

#include "qbeam/core/controller.hpp"
#include "qbeam/core/params.hpp"

namespace qbeam {

inline constexpr double kRadPerDegPerCm = kRadPerDeg / kMPerCm;

// clang-format off
#define QBEAM_PID_PARAMS(X) \
  X(double, kp_rad_per_m, "kp_deg_per_cm", "deg/cm", kRadPerDegPerCm, 0.7, 0.0, 100.0, \
    "Proportional gain: beam degrees per cm of position error.") \
  X(double, ki_rad_per_m_s, "ki_deg_per_cm_s", "deg/(cm*s)", kRadPerDegPerCm, 0.1, 0.0, 100.0, \
    "Integral gain.") \
  X(double, kd_rad_s_per_m, "kd_deg_s_per_cm", "deg*s/cm", kRadPerDegPerCm, 0.3, 0.0, 100.0, \
    "Derivative gain, on the filtered measured velocity (no derivative kick on setpoint steps).") \
  X(double, integral_limit_rad, "integral_limit_deg", "deg", kRadPerDeg, 5.0, 0.0, 45.0, \
    "Largest angle the integral term may contribute (anti-windup).")
// clang-format on

struct PidParams {
  QBEAM_PID_PARAMS(QBEAM_PARAM_MEMBER)
};

/// θ = Kp·e + Ki·∫e − Kd·v, e = x_desired − x (a positive angle rolls the ball towards +x).
/// @note update() is real-time safe.
class PidController final : public Controller {
 public:
  PidController(const PidParams& params, double setpoint_m, double limit_rad)
      : params_(params), setpoint_m_(setpoint_m), limit_rad_(limit_rad) {}
  double update(const Observation& observation, double dt_s) override;
  void reset() override { integral_rad_ = 0.0; }
  void set_setpoint(double setpoint_m) { setpoint_m_ = setpoint_m; }

 private:
  PidParams params_;
  double setpoint_m_;
  double limit_rad_;
  double integral_rad_ = 0.0;
};

}  // namespace qbeam
