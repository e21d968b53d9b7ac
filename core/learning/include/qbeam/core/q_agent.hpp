#pragma once
/// @file Tabular Q-learning: the Q matrix, its update rules and action selection.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "qbeam/core/learning_params.hpp"
#include "qbeam/core/random.hpp"

namespace qbeam {

/// An n×m Q table (rows = states, columns = actions) with visit counts and, when asked for, the
/// transition counts a model-based refinement needs.
/// @note select(), greedy() and update() are real-time safe: every buffer is sized at
/// construction.
class QAgent {
 public:
  QAgent(int states, int actions, const LearningParams& params, std::uint64_t seed);

  [[nodiscard]] int states() const { return static_cast<int>(q_.rows()); }
  [[nodiscard]] int actions() const { return static_cast<int>(q_.cols()); }
  [[nodiscard]] const Eigen::MatrixXd& q() const { return q_; }
  /// Replaces Q (same shape) and keeps the counts.
  void set_q(const Eigen::MatrixXd& q);
  /// Replaces Q and the visit counts (same shapes), e.g. from a saved table.
  void load(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);
  /// Q to zero and every count cleared.
  void reset();
  /// Number of updates of each (state, action).
  [[nodiscard]] const Eigen::MatrixXi& visits() const { return visits_; }
  [[nodiscard]] std::int64_t updates() const { return updates_; }

  /// Restarts the exploration and tie-break stream from `seed`. @note Real-time safe.
  void reseed(std::uint64_t seed) { rng_ = Rng(seed); }
  /// Exploration now (set per trial by the caller's schedule).
  void set_exploration(double epsilon, double temperature);
  /// The action to take in `state` under the configured selection rule.
  int select(int state);
  /// argmax_a Q(state, a), ties by the configured rule (eq. (6)/(9)).
  int greedy(int state);
  /// argmax with ties to the lowest index; deterministic, for policy extraction.
  [[nodiscard]] int greedy_first(int state) const;

  /// One sample: `reward` received in `state` (eq. (7)), `action` taken, `next_state` observed.
  /// Paper eq. (8): Q(x,θ) := R(x) + γ max_θ' Q(x',θ'); the alpha rule moves Q by α towards that.
  void update(int state, int action, double reward, int next_state);

  /// Value iteration on the transition model estimated from the samples seen (eqs. (3)–(4) in
  /// Q form): Q(s,a) = R̄(s,a) + γ Σ T̂(s'|s,a) max Q(s',·) for every (s,a) seen; unseen pairs
  /// keep their Q. Needs params.model != off. Stops after `max_sweeps`, or once no Q moved by
  /// more than `tolerance` × max(1, max |Q|) in a sweep. Returns the sweeps run.
  int model_value_iteration(int max_sweeps, double tolerance);

 private:
  [[nodiscard]] double max_q(int state) const;

  LearningParams params_;
  Eigen::MatrixXd q_;
  Eigen::MatrixXi visits_;
  Eigen::MatrixXd reward_sum_;                    ///< per (s,a), for R̄ of the model
  std::vector<std::uint32_t> transition_counts_;  ///< [s][a][s'] when the model is on
  Eigen::MatrixXi next_lo_;  ///< per (s,a): the lowest s' seen, so sweeps scan only [lo, hi]
  Eigen::MatrixXi next_hi_;
  std::vector<int> ties_;        ///< scratch for random tie-breaking
  std::vector<double> weights_;  ///< scratch for Boltzmann
  Rng rng_;
  double epsilon_ = 0.0;
  double temperature_ = 1.0;
  std::int64_t updates_ = 0;
};

}  // namespace qbeam
