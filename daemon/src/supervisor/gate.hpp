#pragma once
/// @file The gate before a learned controller drives: at the end of a learning session the new
/// tabular and network controllers are tested on the plant model from the standard starts, and
/// the daemon switches to one only if it passed.

#include <optional>
#include <string>
#include <vector>

#include "common/mode.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/mlp.hpp"
#include "qbeam/core/policy.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

/// One controller's test: settled and held in the goal state from every start, never at an end
/// stop.
struct GateTest {
  std::string controller;  ///< tabular or network
  /// What put the controller in: "learning session N", "PUT /q", "PUT /network" or
  /// "POST /network/train".
  std::string source;
  bool passed = false;
  int starts = 0;
  int settled = 0;
  int end_stops = 0;  ///< runs in which the ball reached an end stop
  std::vector<double> failed_starts_m;
  /// "network (PUT /network) passed (settled from 6 of 6 starts)"
  [[nodiscard]] std::string summary() const;
};

struct GateVerdict {
  int session = 0;              ///< the learning session it tested; 0 when none did (uploads)
  std::vector<GateTest> tests;  ///< tabular, network
  Mode wanted = Mode::kIdle;    ///< serve.after_learning
  Mode chosen = Mode::kIdle;    ///< what the loop was switched to, unless overridden
  /// A mode asked for (PUT /mode) after the session was started, which the verdict does not
  /// override: what a person or script asked last holds. Empty when `chosen` was applied.
  std::string overridden_by;
  [[nodiscard]] const GateTest* test_of(Mode mode) const;
  /// The wanted mode failed and the fallback holds the ball instead.
  [[nodiscard]] bool held_by_fallback() const {
    return chosen != wanted && chosen != Mode::kTabular && chosen != Mode::kNetwork;
  }
  /// One line for the log: the tests, then what comes of them (which mode is switched to), or
  /// `instead` when something else does (learn.until=gate: learning goes on in another round).
  [[nodiscard]] std::string summary(const std::string& instead = "") const;
};

/// Tests `policy` and `network` on config's plant model from sweep_starts_m(config).
std::vector<GateTest> run_gate(const ExperimentConfig& config, const TabularPolicy& policy,
                               const Mlp& network, const std::string& source);
/// The same test for one controller put in by an upload or a training (`source`).
GateTest gate_tabular(const ExperimentConfig& config, const TabularPolicy& policy,
                      std::string source);
GateTest gate_network(const ExperimentConfig& config, const Mlp& network, std::string source);

/// The newest verdict, shared between the session worker, the API and the metrics.
class GateRecord {
 public:
  void set(GateVerdict verdict);
  /// A controller was replaced (PUT /q, PUT /network, training): its test no longer applies.
  void forget(std::string_view controller);
  /// learn.until=gate: the other learned controller passed, and `mode` is switched to.
  void chose(Mode mode);
  /// The newest verdict's mode was not applied: `asked` was asked for since.
  void overridden(std::string asked);
  /// A controller was replaced and tested again: `test` takes the place of its old one.
  void replace(GateTest test);
  [[nodiscard]] std::optional<GateVerdict> get() const;

 private:
  mutable Mutex mutex_;
  std::optional<GateVerdict> verdict_ QBEAM_GUARDED_BY(mutex_);
};

}  // namespace qbeam::daemon
