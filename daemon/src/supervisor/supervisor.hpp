#pragma once
/// @file Everything off the real-time loop, wired together: the state directory, the session log,
/// the telemetry history, the model refiner, the learning sessions and housekeeping. Each is a
/// class of its own; the Supervisor owns them, loads the saved state at start and saves it at
/// the end. The API backend (api_backend/) reads and drives them; none of them is ever called
/// by the loop, and the loop never takes a lock any of them holds.

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>

#include "config/serve_config.hpp"
#include "loop/loop_handle.hpp"
#include "plant/firmata/calibration.hpp"
#include "qbeam/core/thread_safety.hpp"
#include "supervisor/calibration_state.hpp"
#include "supervisor/commissioning.hpp"
#include "supervisor/housekeeping.hpp"
#include "supervisor/identifications.hpp"
#include "supervisor/learning_sessions.hpp"
#include "supervisor/model_refiner.hpp"
#include "supervisor/network_slot.hpp"
#include "supervisor/runtime_config.hpp"
#include "supervisor/session_log.hpp"
#include "supervisor/state_store.hpp"
#include "supervisor/telemetry_history.hpp"

namespace qbeam::daemon {

/// How serve set the process up, as status and metrics report it. Set before the API starts.
struct ServeFacts {
  bool realtime = false;  ///< the loop runs SCHED_FIFO
  bool memory_locked = false;
  std::string memory_lock_error;  ///< why mlockall failed, or "off" (serve.lock_memory=false)
  bool pm_qos_held = false;
  int pm_qos_latency_us = -1;
  std::string pm_qos_error;  ///< why the PM QoS request is not held
};

class Supervisor {
 public:
  Supervisor(LoopHandle& loop, const ServeConfig& config);

  // --- serve's main thread ---
  /// Loads q.json, network.json and the trial index; a file that does not load is moved aside.
  /// True when it installed what was learned: a tabular policy and a network.
  bool load_saved_state();
  /// The mode to resume in with what load_saved_state() installed: serve.after_learning if its
  /// controller passes the gate (as at a session's end), else serve.gate_fallback.
  Mode resume_mode();
  void tick(std::int64_t now_ns, double wall_period_s) {
    housekeeping_.tick(now_ns, wall_period_s);
  }
  /// Ends waits of telemetry readers and refuses commands from then on (503 shutting_down), so
  /// that nothing moves the beam once shutdown has levelled it.
  void shut_down();
  /// After the loop stopped: Q, the network and the session record saved.
  void persist_all() { sessions_.persist_all(); }

  // --- any thread ---
  [[nodiscard]] bool closing() const { return closing_.load(); }
  [[nodiscard]] LoopHandle& loop() { return loop_; }
  /// The configuration as the daemon started: what PATCH /config cannot change.
  [[nodiscard]] const ServeConfig& fixed() const { return fixed_; }
  [[nodiscard]] RuntimeConfig& config() { return config_; }
  [[nodiscard]] StateStore& store() { return store_; }
  [[nodiscard]] SessionLog& session_log() { return log_; }
  [[nodiscard]] TelemetryHistory& history() { return history_; }
  [[nodiscard]] NetworkSlot& network() { return network_; }
  [[nodiscard]] LearningSessions& sessions() { return sessions_; }
  [[nodiscard]] Identifications& identifications() { return identifications_; }
  [[nodiscard]] Commissioning& commissioning() { return commissioning_; }
  [[nodiscard]] Housekeeping& housekeeping() { return housekeeping_; }
  [[nodiscard]] CalibrationState& calibration() { return calibration_; }
  [[nodiscard]] ServeFacts& facts() { return facts_; }
  [[nodiscard]] std::int64_t started_ns() const { return started_ns_; }

 private:
  LoopHandle& loop_;
  const ServeConfig fixed_;
  const std::int64_t started_ns_;
  std::atomic<bool> closing_{false};
  RuntimeConfig config_;
  StateStore store_;
  SessionLog log_;
  TelemetryHistory history_;
  ModelRefiner refiner_;
  NetworkSlot network_;
  CalibrationState calibration_;
  ServeFacts facts_;
  LearningSessions sessions_;
  Identifications identifications_;
  Commissioning commissioning_;
  Housekeeping housekeeping_;
  /// What load_saved_state() installed, until resume_mode() has tested it.
  struct Loaded {
    Eigen::MatrixXd q;
    Eigen::MatrixXi visits;
    Mlp network;
  };
  std::optional<Loaded> loaded_;
};

}  // namespace qbeam::daemon
