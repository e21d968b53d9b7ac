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

int network_input_count(const ExperimentConfig& config) {
  if (config.net.inputs == NetworkInputs::kObserver) {
    return 3;
  }
  return config.learn.velocity_levels > 1 ? 2 : 1;
}

Mlp with_controller_inputs(const ExperimentConfig& config, Mlp net) {
  if (config.net.inputs == NetworkInputs::kObserver && net.inputs() == 2) {
    return with_extra_input(net, -config.learn.action_limit_rad, config.learn.action_limit_rad);
  }
  return net;
}

NetworkController make_network_controller(const ExperimentConfig& config, Mlp net) {
  if (config.net.inputs == NetworkInputs::kObserver) {
    return {std::move(net), config.learn.action_limit_rad, config.plant, config.sensor,
            config.learn.period_s};
  }
  return {std::move(net), config.learn.action_limit_rad};
}

}  // namespace qbeam
