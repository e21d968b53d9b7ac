#include "qbeam/core/network_controller.hpp"

#include <algorithm>

namespace qbeam {

double NetworkController::update(const Observation& observation, double /*dt_s*/) {
  const std::array<double, 2> input{observation.position_m, observation.velocity_m_s};
  const double angle =
      net_.forward(std::span<const double>(input.data(), static_cast<std::size_t>(net_.inputs())));
  return std::clamp(angle, -limit_rad_, limit_rad_);
}

}  // namespace qbeam
