#pragma once
/// @file The LQR baseline, designed from the model and the period.

#include <Eigen/Core>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/ball_observer.hpp"
#include "qbeam/core/controller.hpp"
#include "qbeam/core/params.hpp"

namespace qbeam {

// clang-format off
#define QBEAM_LQR_PARAMS(X) \
  X(double, position_scale_m, "position_scale_cm", "cm", kMPerCm, 5.0, 0.1, 100.0, \
    "Bryson's rule: the position error that costs as much as the full angle (eq. M6); smaller is stiffer.") \
  X(double, angle_scale_fraction, "angle_scale_fraction", "", 1.0, 1.0, 0.05, 10.0, \
    "Bryson's rule: the angle that costs as much, as a share of the beam's angle limit.") \
  X(double, error_clip_m, "error_clip_cm", "cm", kMPerCm, 3.0, 0.1, 200.0, \
    "Largest position error the feedback acts on: a long step approaches at a bounded speed instead of overshooting.") \
  X(double, friction_band_m, "friction_band_cm", "cm", kMPerCm, 0.7, 0.0, 20.0, \
    "Within this distance of the setpoint no friction compensation (eq. M5): friction may hold the ball there.") \
  X(double, design_viscous_friction_per_s, "design_viscous_friction_per_s", "1/s", 1.0, 0.0, 0.0, 100.0, \
    "Design the gain, filter and compensation as if the viscous friction were this; 0 = the plant model's. A rig without an identified model gets 0.5, the light end of a bench rig's range (docs/MODEL.md, \"The LQR of a rig not yet identified\").")
// clang-format on

struct LqrParams {
  QBEAM_LQR_PARAMS(QBEAM_PARAM_MEMBER)
};

/// The LQR baseline designed from the model and the period (docs/MODEL.md, eq. M6): u = −K z on
/// the Kalman filter's estimate z = [x − x_d (clipped to error_clip), v, α], with K from the DARE
/// of the ZOH-discretised model and Bryson's weights (Q = T/position_scale², R =
/// T/(angle_scale_fraction·limit)², continuous-time costs over the period), plus the friction
/// compensation of eq. M5. The model is the plant's, with design_viscous_friction_per_s for its
/// viscous friction when that is set. @note update() is real-time safe.
class LqrController final : public Controller {
 public:
  LqrController(const LqrParams& params, const BallBeamParams& plant, const SensorParams& sensor,
                double period_s, double setpoint_m, double limit_rad);
  double update(const Observation& observation, double dt_s) override;
  void reset() override { observer_.reset(); }
  void set_setpoint(double setpoint_m) { setpoint_m_ = setpoint_m; }
  /// K over [x − x_d, v, α].
  [[nodiscard]] const Eigen::RowVector3d& gain() const { return gain_; }
  [[nodiscard]] const BallObserver& observer() const { return observer_; }

 private:
  struct Designed {};
  /// `model` is already the design model.
  LqrController(const LqrParams& params, const BallBeamParams& model, const SensorParams& sensor,
                double period_s, double setpoint_m, double limit_rad, Designed tag);

  Eigen::RowVector3d gain_;
  BallObserver observer_;
  FrictionCompensation friction_;
  double error_clip_m_;
  double setpoint_m_;
  double limit_rad_;
};

/// Bryson's discrete weights for a model sampled every `period_s` (eq. M6): the gain K of
/// u = −K [x − x_d, v, α].
Eigen::RowVector3d design_lqr_gain(const BallBeamParams& plant, double period_s,
                                   double position_scale_m, double angle_scale_rad);

}  // namespace qbeam
