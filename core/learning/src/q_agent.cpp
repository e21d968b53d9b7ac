#include "qbeam/core/q_agent.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace qbeam {

QAgent::QAgent(int states, int actions, const LearningParams& params, std::uint64_t seed)
    : params_(params),
      q_(Eigen::MatrixXd::Zero(states, actions)),
      visits_(Eigen::MatrixXi::Zero(states, actions)),
      reward_sum_(Eigen::MatrixXd::Zero(states, actions)),
      ties_(static_cast<std::size_t>(actions)),
      weights_(static_cast<std::size_t>(actions)),
      rng_(seed) {
  if (states < 1 || actions < 1) {
    throw std::invalid_argument("QAgent needs at least one state and one action");
  }
  if (params_.model != ModelUse::kOff) {
    next_lo_ = Eigen::MatrixXi::Constant(states, actions, states);
    next_hi_ = Eigen::MatrixXi::Constant(states, actions, -1);
    transition_counts_.assign(static_cast<std::size_t>(states) * static_cast<std::size_t>(actions) *
                                  static_cast<std::size_t>(states),
                              0U);
  }
}

void QAgent::set_q(const Eigen::MatrixXd& q) {
  if (q.rows() != q_.rows() || q.cols() != q_.cols()) {
    throw std::invalid_argument("Q table shape does not match the agent");
  }
  q_ = q;
}

void QAgent::load(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
  if (visits.rows() != visits_.rows() || visits.cols() != visits_.cols()) {
    throw std::invalid_argument("visit counts' shape does not match the agent");
  }
  set_q(q);
  visits_ = visits;
}

void QAgent::reset() {
  q_.setZero();
  visits_.setZero();
  reward_sum_.setZero();
  std::fill(transition_counts_.begin(), transition_counts_.end(), 0U);
  next_lo_.setConstant(states());
  next_hi_.setConstant(-1);
  updates_ = 0;
}

void QAgent::set_exploration(double epsilon, double temperature) {
  epsilon_ = epsilon;
  temperature_ = temperature;
}

double QAgent::max_q(int state) const { return q_.row(state).maxCoeff(); }

int QAgent::greedy_first(int state) const {
  int best = 0;
  for (int a = 1; a < actions(); ++a) {
    if (q_(state, a) > q_(state, best)) {
      best = a;
    }
  }
  return best;
}

int QAgent::greedy(int state) {
  if (params_.tie_break == TieBreak::kFirst) {
    return greedy_first(state);
  }
  const double best = max_q(state);
  int count = 0;
  for (int a = 0; a < actions(); ++a) {
    if (q_(state, a) == best) {
      ties_[static_cast<std::size_t>(count++)] = a;
    }
  }
  return ties_[static_cast<std::size_t>(rng_.uniform_int(count))];
}

int QAgent::select(int state) {
  switch (params_.selection) {
    case Selection::kGreedy:
      return greedy(state);
    case Selection::kEpsilonGreedy:
      if (rng_.uniform01() < epsilon_) {
        return rng_.uniform_int(actions());
      }
      return greedy(state);
    case Selection::kBoltzmann: {
      // p(a) ∝ exp((Q(s,a) − max Q(s,·)) / T); shifting by the max keeps exp in range.
      const double best = max_q(state);
      double total = 0.0;
      for (int a = 0; a < actions(); ++a) {
        const double w = std::exp((q_(state, a) - best) / temperature_);
        weights_[static_cast<std::size_t>(a)] = w;
        total += w;
      }
      double pick = rng_.uniform01() * total;
      for (int a = 0; a < actions(); ++a) {
        pick -= weights_[static_cast<std::size_t>(a)];
        if (pick < 0.0) {
          return a;
        }
      }
      return actions() - 1;
    }
  }
  return 0;
}

void QAgent::update(int state, int action, double reward, int next_state) {
  // Paper eq. (8): Q(x,θ) := R(x) + γ max_θ' Q(x',θ')
  const double target = reward + params_.gamma * max_q(next_state);
  double& q = q_(state, action);
  if (params_.update == UpdateRule::kPaper) {
    q = target;
  } else {
    q += params_.alpha * (target - q);
  }
  ++visits_(state, action);
  reward_sum_(state, action) += reward;
  if (!transition_counts_.empty()) {
    const auto index = (static_cast<std::size_t>(state) * static_cast<std::size_t>(actions()) +
                        static_cast<std::size_t>(action)) *
                           static_cast<std::size_t>(states()) +
                       static_cast<std::size_t>(next_state);
    ++transition_counts_[index];
    next_lo_(state, action) = std::min(next_lo_(state, action), next_state);
    next_hi_(state, action) = std::max(next_hi_(state, action), next_state);
  }
  ++updates_;
}

int QAgent::model_value_iteration(int max_sweeps, double tolerance) {
  if (transition_counts_.empty()) {
    throw std::logic_error("model_value_iteration needs the transition model (learn.model)");
  }
  const int n = states();
  const int m = actions();
  // The counts are dense for O(1) updates; sweeps run over their non-zeros only.
  struct Pair {
    int state;
    int action;
    std::size_t begin;
    std::size_t end;
  };
  std::vector<Pair> pairs;
  std::vector<std::pair<int, double>> next;  // (s', count)
  for (int s = 0; s < n; ++s) {
    for (int a = 0; a < m; ++a) {
      if (visits_(s, a) == 0) {
        continue;
      }
      const auto base = (static_cast<std::size_t>(s) * static_cast<std::size_t>(m) +
                         static_cast<std::size_t>(a)) *
                        static_cast<std::size_t>(n);
      const std::size_t begin = next.size();
      for (int s2 = next_lo_(s, a); s2 <= next_hi_(s, a); ++s2) {
        const auto count = transition_counts_[base + static_cast<std::size_t>(s2)];
        if (count != 0U) {
          next.emplace_back(s2, static_cast<double>(count));
        }
      }
      pairs.push_back(Pair{s, a, begin, next.size()});
    }
  }
  // Gauss–Seidel by state: V(s) = max Q(s,·) is refreshed as soon as a state's actions are
  // updated, which converges in far fewer sweeps than updating from the previous sweep's V.
  Eigen::VectorXd v(n);
  for (int s = 0; s < n; ++s) {
    v(s) = max_q(s);
  }
  int sweep = 0;
  while (sweep < max_sweeps) {
    ++sweep;
    double change = 0.0;
    for (std::size_t p = 0; p < pairs.size(); ++p) {
      const Pair& pair = pairs[p];
      double expected = 0.0;
      for (std::size_t k = pair.begin; k < pair.end; ++k) {
        expected += next[k].second * v(next[k].first);
      }
      // Eq. (3) in Q form, with T̂ = counts / visits and R̄ = mean reward seen.
      const double seen = visits_(pair.state, pair.action);
      const double updated =
          (reward_sum_(pair.state, pair.action) + params_.gamma * expected) / seen;
      double& q = q_(pair.state, pair.action);
      change = std::max(change, std::abs(updated - q));
      q = updated;
      if (p + 1 == pairs.size() || pairs[p + 1].state != pair.state) {
        v(pair.state) = max_q(pair.state);
      }
    }
    if (change < tolerance * std::max(1.0, q_.cwiseAbs().maxCoeff())) {
      break;
    }
  }
  return sweep;
}

}  // namespace qbeam
