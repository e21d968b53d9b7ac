#include "supervisor/model_refiner.hpp"

#include "qbeam/core/q_agent.hpp"

namespace qbeam::daemon {

void ModelRefiner::record(const TelemetrySample& sample) {
  const bool follows = have_previous_ && sample.sequence == previous_.sequence + 1 &&
                       sample.trial == previous_.trial &&
                       sample.iteration == previous_.iteration + 1;
  if (follows && enabled()) {
    const Observation before{previous_.time_s, previous_.position_m, previous_.velocity_m_s};
    const Observation after{sample.time_s, sample.position_m, sample.velocity_m_s};
    int action = -1;
    for (int a = 0; a < space_.actions(); ++a) {
      action = space_.action_rad(a) == previous_.angle_rad ? a : action;
    }
    if (action >= 0) {
      // The same reward the learner paid: eq. (7) plus the penalties on the angle taken.
      const double reward = space_.reward(before, previous_.angle_rad, angle_before_previous_);
      const MutexLock lock(mutex_);
      transitions_.push_back(
          Transition{space_.state_of(before), action, reward, space_.state_of(after)});
    }
  }
  angle_before_previous_ =
      have_previous_ && sample.trial == previous_.trial ? previous_.angle_rad : 0.0;
  previous_ = sample;
  have_previous_ = true;
}

int ModelRefiner::refine(Eigen::MatrixXd& q, Eigen::MatrixXi& visits) {
  QAgent model(space_.states(), space_.actions(), learn_, 1);
  {
    const MutexLock lock(mutex_);
    for (const auto& t : transitions_) {
      model.update(t.state, t.action, t.reward, t.next_state);
    }
  }
  model.set_q(q);
  const int sweeps = model.model_value_iteration(learn_.model_sweeps, learn_.model_tolerance);
  q = model.q();
  visits = model.visits();
  return sweeps;
}

std::size_t ModelRefiner::samples() const {
  const MutexLock lock(mutex_);
  return transitions_.size();
}

}  // namespace qbeam::daemon
