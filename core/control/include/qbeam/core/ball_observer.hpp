#pragma once
/// @file What the model-based baselines share: a Kalman filter on the linearised plant that
/// estimates the ball's velocity and the beam's angle from the position readings, and the
/// friction compensation the linear model cannot express (docs/MODEL.md, eqs. M4-M5).

#include <Eigen/Core>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/linear_model.hpp"
#include "qbeam/core/sensor_model.hpp"

namespace qbeam {

/// The state z = [x, v, α] of the linear model (eq. M3), estimated by a steady-state Kalman
/// filter: measurement x (the sensor's noise and quantisation as its variance), process noise as
/// an unknown acceleration of kAccelerationNoise (friction and what else the model lacks).
/// @note correct() and predict() are real-time safe.
class BallObserver {
 public:
  static constexpr double kAccelerationNoise_m_s2 = 0.3;

  BallObserver(const BallBeamParams& plant, const SensorParams& sensor, double period_s);

  /// Forgets the estimate: the next reading starts it at rest, beam level.
  void reset() { primed_ = false; }
  /// The estimate once the reading `position_m` is taken into account.
  const Eigen::Vector3d& correct(double position_m);
  /// Advances the estimate one period under the command `angle_rad`.
  void predict(double angle_rad);

  [[nodiscard]] const LinearModel& model() const { return model_; }
  [[nodiscard]] const Eigen::Vector3d& gain() const { return gain_; }

 private:
  LinearModel model_;
  Eigen::Vector3d gain_;
  Eigen::Vector3d estimate_ = Eigen::Vector3d::Zero();
  bool primed_ = false;
};

/// The tilt that cancels the rail's friction while the ball is away from the setpoint (eq. M5):
/// at rest, the breakaway friction's; rolling towards the setpoint, the rolling friction's;
/// rolling away, none (friction then helps). Within `band_m` of the setpoint it is 0, so a ball
/// friction holds there stays.
class FrictionCompensation {
 public:
  static constexpr double kRestSpeed_m_s = 0.01;

  FrictionCompensation(const BallBeamParams& plant, double band_m);
  /// `error_m` = setpoint − x; `velocity_m_s` along +x.
  [[nodiscard]] double angle_rad(double error_m, double velocity_m_s) const;

 private:
  double breakaway_rad_;
  double rolling_rad_;
  double band_m_;
};

}  // namespace qbeam
