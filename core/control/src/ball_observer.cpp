#include "qbeam/core/ball_observer.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

namespace qbeam {

BallObserver::BallObserver(const BallBeamParams& plant, const SensorParams& sensor, double period_s)
    : model_(discretise_ball_beam(plant, period_s)) {
  // Measurement variance: white noise and the ADC's quantisation step over the rail (eq. M4).
  const double step_m =
      sensor.adc_bits > 0 ? plant.beam_length_m / std::ldexp(1.0, sensor.adc_bits) : 0.0;
  const double r = std::max(sensor.noise_m * sensor.noise_m + step_m * step_m / 12.0, 1e-10);
  Eigen::Matrix3d w = Eigen::Matrix3d::Zero();
  w(0, 0) = 1e-12;
  w(1, 1) = kAccelerationNoise_m_s2 * kAccelerationNoise_m_s2 * period_s;
  w(2, 2) = 1e-12;
  // The Riccati recursion of the filter to its fixed point: P⁻ = A P Aᵀ + W, K = P⁻Cᵀ/(C P⁻Cᵀ + r).
  Eigen::Matrix3d p = Eigen::Matrix3d::Identity() * 1e-4;
  for (int i = 0; i < 100000; ++i) {
    const Eigen::Matrix3d prior = model_.a * p * model_.a.transpose() + w;
    const Eigen::Vector3d k = prior.col(0) / (prior(0, 0) + r);
    Eigen::Matrix3d next = prior - k * prior.row(0);
    const double change = (next - p).lpNorm<Eigen::Infinity>();
    p = next;
    gain_ = k;
    if (change <= 1e-14) {
      break;
    }
  }
}

const Eigen::Vector3d& BallObserver::correct(double position_m) {
  if (!primed_) {
    estimate_ << position_m, 0.0, 0.0;
    primed_ = true;
  }
  estimate_ += gain_ * (position_m - estimate_(0));
  return estimate_;
}

void BallObserver::predict(double angle_rad) {
  estimate_ = model_.a * estimate_ + model_.b * angle_rad;
}

FrictionCompensation::FrictionCompensation(const BallBeamParams& plant, double band_m)
    : breakaway_rad_(
          std::asin(std::min(1.0, 7.0 / 5.0 * plant.breakaway_friction_m_s2 / plant.gravity_m_s2))),
      rolling_rad_(
          std::asin(std::min(1.0, 7.0 / 5.0 * plant.coulomb_friction_m_s2 / plant.gravity_m_s2))),
      band_m_(band_m) {}

double FrictionCompensation::angle_rad(double error_m, double velocity_m_s) const {
  if (std::abs(error_m) <= band_m_) {
    return 0.0;
  }
  const double towards = error_m > 0.0 ? 1.0 : -1.0;
  if (std::abs(velocity_m_s) < kRestSpeed_m_s) {
    return towards * breakaway_rad_;
  }
  return velocity_m_s * towards > 0.0 ? towards * rolling_rad_ : 0.0;
}

}  // namespace qbeam
