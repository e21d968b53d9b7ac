#pragma once
/// @file The approximated policy π̃*(s) as a controller (the paper's Table 2, step 7).

#include <array>
#include <optional>

#include "qbeam/core/ball_observer.hpp"
#include "qbeam/core/controller.hpp"
#include "qbeam/core/mlp.hpp"

namespace qbeam {

/// Where the network's inputs come from.
enum class NetworkInputs {
  kReadings,  ///< the reading and its filtered finite difference (the paper's, and the daemon's)
  kObserver,  ///< the model's Kalman estimate of position and velocity (BallObserver, eq. M4)
};

/// Feeds (position) or (position, velocity) to the network; the output, clipped to
/// ±limit_rad, is the commanded beam angle.
/// @note update() is real-time safe.
class NetworkController final : public Controller {
 public:
  NetworkController(Mlp net, double limit_rad) : net_(std::move(net)), limit_rad_(limit_rad) {}
  /// Inputs from the Kalman filter of `plant`'s linear model sampled every `period_s`, the same
  /// observer the model-based baselines act on: at a long period the finite difference of two
  /// readings is a poor velocity, and the filter also knows the command it is following.
  NetworkController(Mlp net, double limit_rad, const BallBeamParams& plant,
                    const SensorParams& sensor, double period_s)
      : net_(std::move(net)),
        limit_rad_(limit_rad),
        observer_(std::in_place, plant, sensor, period_s) {}
  double update(const Observation& observation, double dt_s) override;
  void reset() override;
  [[nodiscard]] const Mlp& network() const { return net_; }

 private:
  Mlp net_;
  double limit_rad_;
  std::optional<BallObserver> observer_;
};

}  // namespace qbeam
