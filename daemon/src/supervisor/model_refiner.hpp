#pragma once
/// @file learn.model: the learner's samples (s, a, R, s') rebuilt from the telemetry, and value
/// iteration on the transition model estimated from them, off the loop (it does not fit in a
/// period).

#include <Eigen/Core>
#include <vector>

#include "loop/control_loop.hpp"
#include "qbeam/core/learning_params.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

class ModelRefiner {
 public:
  ModelRefiner(const LearningSpace& space, const LearningParams& learn)
      : space_(space), learn_(learn) {}

  [[nodiscard]] bool enabled() const { return learn_.model != ModelUse::kOff; }
  /// The housekeeping thread, every sample of a learning trial in order.
  void record(const TelemetrySample& sample);
  /// Value iteration from `q` on every sample so far; `q` and `visits` become the refined table.
  /// Any thread (the session worker); returns the sweeps.
  int refine(Eigen::MatrixXd& q, Eigen::MatrixXi& visits);
  [[nodiscard]] std::size_t samples() const;

 private:
  struct Transition {
    int state;
    int action;
    double reward;
    int next_state;
  };

  const LearningSpace& space_;
  const LearningParams learn_;  ///< model.* keys are fixed while running
  mutable Mutex mutex_;         ///< guards transitions_
  std::vector<Transition> transitions_ QBEAM_GUARDED_BY(mutex_);
  // the housekeeping thread's own
  TelemetrySample previous_;
  bool have_previous_ = false;
  double angle_before_previous_ = 0.0;
};

}  // namespace qbeam::daemon
