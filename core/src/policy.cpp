#include "qbeam/core/policy.hpp"

namespace qbeam {

TabularPolicy extract_policy(const LearningSpace& space, const QAgent& agent) {
  TabularPolicy policy;
  const auto n = static_cast<std::size_t>(space.states());
  policy.action.assign(n, -1);
  policy.angle_rad.assign(n, 0.0);
  for (int s = 0; s < space.states(); ++s) {
    if (agent.visits().row(s).sum() == 0) {
      continue;
    }
    const int best = agent.greedy_first(s);  // eq. (9)
    policy.action[static_cast<std::size_t>(s)] = best;
    policy.angle_rad[static_cast<std::size_t>(s)] = space.action_rad(best);
  }
  return policy;
}

double TabularController::update(const Observation& observation, double /*dt_s*/) {
  return policy_.angle_rad[static_cast<std::size_t>(space_.state_of(observation))];
}

}  // namespace qbeam
