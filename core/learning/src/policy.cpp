#include "qbeam/core/policy.hpp"

namespace qbeam {

TabularPolicy extract_policy(const LearningSpace& space, const Eigen::MatrixXd& q,
                             const Eigen::MatrixXi& visits) {
  TabularPolicy policy;
  const auto n = static_cast<std::size_t>(space.states());
  policy.action.assign(n, -1);
  policy.angle_rad.assign(n, 0.0);
  for (int s = 0; s < space.states(); ++s) {
    if (visits.row(s).sum() == 0) {
      continue;
    }
    int best = 0;  // eq. (9), ties to the lowest angle
    for (int a = 1; a < static_cast<int>(q.cols()); ++a) {
      if (q(s, a) > q(s, best)) {
        best = a;
      }
    }
    policy.action[static_cast<std::size_t>(s)] = best;
    policy.angle_rad[static_cast<std::size_t>(s)] = space.action_rad(best);
  }
  return policy;
}

TabularPolicy extract_policy(const LearningSpace& space, const QAgent& agent) {
  return extract_policy(space, agent.q(), agent.visits());
}

double TabularController::update(const Observation& observation, double /*dt_s*/) {
  return policy_.angle_rad[static_cast<std::size_t>(space_.state_of(observation))];
}

}  // namespace qbeam
