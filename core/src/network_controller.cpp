#include "qbeam/core/network_controller.hpp"

#include <algorithm>

namespace qbeam {

double NetworkController::update(const Observation& observation, double /*dt_s*/) {
  std::array<double, 3> input{observation.position_m, observation.velocity_m_s, 0.0};
  if (observer_) {
    const Eigen::Vector3d& z = observer_->correct(observation.position_m);
    input = {z(0), z(1), z(2)};
  }
  const double angle =
      net_.forward(std::span<const double>(input.data(), static_cast<std::size_t>(net_.inputs())));
  const double command = std::clamp(angle, -limit_rad_, limit_rad_);
  if (observer_) {
    observer_->predict(command);
  }
  return command;
}

void NetworkController::reset() {
  if (observer_) {
    observer_->reset();
  }
}

}  // namespace qbeam
