#pragma once
/// @file The approximated policy π̃*(s) as a controller (the paper's Table 2, step 7).

#include <array>

#include "qbeam/core/controller.hpp"
#include "qbeam/core/mlp.hpp"

namespace qbeam {

/// Feeds (position) or (position, velocity) to the network; the output, clipped to
/// ±limit_rad, is the commanded beam angle.
/// @note update() is real-time safe.
class NetworkController final : public Controller {
 public:
  NetworkController(Mlp net, double limit_rad) : net_(std::move(net)), limit_rad_(limit_rad) {}
  double update(const Observation& observation, double dt_s) override;
  [[nodiscard]] const Mlp& network() const { return net_; }

 private:
  Mlp net_;
  double limit_rad_;
};

}  // namespace qbeam
