#pragma once
/// @file The approximated policy π̃*(s) as a controller (the paper's Table 2, step 7).

#include <array>
#include <optional>

#include "qbeam/core/ball_observer.hpp"
#include "qbeam/core/controller.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/mlp.hpp"
#include "qbeam/core/network_fit.hpp"

namespace qbeam {

/// Feeds (position), (position, velocity) or, on the observer, (position, velocity, beam angle)
/// to the network; the output, clipped to ±limit_rad, is the commanded beam angle.
/// @note update() is real-time safe.
class NetworkController final : public Controller {
 public:
  NetworkController(Mlp net, double limit_rad) : net_(std::move(net)), limit_rad_(limit_rad) {}
  /// Inputs from the Kalman filter of `plant`'s linear model sampled every `period_s`, the same
  /// observer the model-based baselines act on: at a long period the finite difference of two
  /// readings is a poor velocity, and the filter also knows the angle the beam has reached. The
  /// first constructor's network of three inputs sees a beam angle of 0.
  NetworkController(Mlp net, double limit_rad, const BallBeamParams& plant,
                    const SensorParams& sensor, double period_s)
      : net_(std::move(net)),
        limit_rad_(limit_rad),
        observer_(std::in_place, plant, sensor, period_s) {}
  double update(const Observation& observation, double dt_s) override;
  void reset() override;
  [[nodiscard]] const Mlp& network() const { return net_; }
  /// The same network with other weights (Mlp::set_parameters), on the same observer: what a
  /// search over weights evaluates without solving the filter's Riccati equation again.
  void set_parameters(const Eigen::VectorXd& parameters) { net_.set_parameters(parameters); }

 private:
  Mlp net_;
  double limit_rad_;
  std::optional<BallObserver> observer_;
};

/// The inputs a network of `config` has: its state's dimensions on the readings, three on the
/// observer.
int network_input_count(const ExperimentConfig& config);

/// `net`, fitted over the table's state, with the inputs make_network_controller(config, ...)
/// feeds it: on the observer a network of (position, velocity) gains the estimated beam angle,
/// which the table does not hold, as a third input over the commands' range that starts with no
/// weight (with_extra_input), for a refinement to use. Otherwise `net` as it is.
Mlp with_controller_inputs(const ExperimentConfig& config, Mlp net);

/// The controller `config` drives `net` with: on config.net.inputs, with the observer of
/// config.plant sampled every config.learn.period_s.
NetworkController make_network_controller(const ExperimentConfig& config, Mlp net);

}  // namespace qbeam
