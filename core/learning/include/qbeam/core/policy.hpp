#pragma once
/// @file The greedy policy extracted from Q (eq. (9)) and the controller that applies it.

#include <vector>

#include "qbeam/core/controller.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/q_agent.hpp"

namespace qbeam {

/// π*(s) = argmax_θ Q(s, θ) per state (ties to the lowest angle).
struct TabularPolicy {
  std::vector<int> action;        ///< per state; -1 where the state was never visited
  std::vector<double> angle_rad;  ///< per state; 0 (level) where never visited
};

/// Paper eq. (9): π*(x) := argmax_θ Q(x, θ). States never visited get no action and a level beam.
TabularPolicy extract_policy(const LearningSpace& space, const QAgent& agent);
TabularPolicy extract_policy(const LearningSpace& space, const Eigen::MatrixXd& q,
                             const Eigen::MatrixXi& visits);

/// Applies a tabular policy: the angle of the state the observation falls in.
class TabularController final : public Controller {
 public:
  TabularController(const LearningSpace& space, TabularPolicy policy)
      : space_(space), policy_(std::move(policy)) {}
  double update(const Observation& observation, double dt_s) override;

 private:
  const LearningSpace& space_;
  TabularPolicy policy_;
};

/// Holds one angle (manual mode, open-loop runs).
class ConstantController final : public Controller {
 public:
  explicit ConstantController(double angle_rad) : angle_rad_(angle_rad) {}
  double update(const Observation& /*observation*/, double /*dt_s*/) override { return angle_rad_; }

 private:
  double angle_rad_;
};

}  // namespace qbeam
