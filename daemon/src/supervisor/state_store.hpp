#pragma once
/// @file The state directory: every file the daemon saves (q.json, network.json, the trial logs,
/// sessions.json), written atomically, and the health of those writes as status.persistence
/// reports it. Never used by the loop.

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <set>
#include <string>

#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/mlp.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

/// What the daemon could not save.
struct PersistenceHealth {
  std::uint64_t failures = 0;     ///< failed writes since start
  std::string failing_since;      ///< UTC, since the oldest item still unsaved failed
  std::string last_error;         ///< the newest failure's sentence
  std::set<std::string> unsaved;  ///< q, network, sessions, trial_logs: their last write failed
  bool logs_paused = false;       ///< trial logs skipped: free space below the reserve
  bool writable = true;           ///< the state directory took a test write at start
  double reserve_bytes = 0.0;     ///< serve.state_reserve_kb

  [[nodiscard]] bool ok() const { return unsaved.empty() && writable; }
};

class StateStore {
 public:
  StateStore(std::filesystem::path dir, double reserve_bytes);

  [[nodiscard]] const std::filesystem::path& dir() const { return dir_; }
  /// Temporary files of writes a crash interrupted (the real files are whole: written by rename).
  void remove_temporaries() const;
  /// Writes `text` to `path` atomically and records the outcome for `what`; false (logged) when
  /// it failed: the last good file stays.
  bool save(const std::filesystem::path& path, const std::string& text, const char* what);
  /// q.json. Writers are ordered: the one that writes last writes the table it was given last.
  void save_q(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);
  /// q.json from `snapshot()`, taken under the same order: whichever thread saves last saves the
  /// newest table.
  template <class Snapshot>
  void save_q_from(const Snapshot& snapshot) {
    const MutexLock lock(q_writers_);
    Eigen::MatrixXd q;
    Eigen::MatrixXi visits;
    snapshot(q, visits);
    write_q(q, visits);
  }
  void save_network(const std::string& document);
  /// Whether the trial logs may take more space: false (logged once) below the reserve.
  bool room_for_logs();
  /// The state directory refused the test write at start.
  void set_unwritable(const std::string& error);
  /// Records a write of `what` done elsewhere (sessions.json under the session log's lock).
  void note_save(const char* what, const std::string& error);
  [[nodiscard]] PersistenceHealth health() const;

  /// q.json, when there is one that loads; one that does not is moved aside (logged).
  [[nodiscard]] std::optional<std::pair<Eigen::MatrixXd, Eigen::MatrixXi>> load_q(
      const LearningSpace& space) const;
  /// network.json, the same way, if it has `inputs` inputs (network_input_count).
  [[nodiscard]] std::optional<Mlp> load_network(int inputs) const;

  /// Moves a file that does not load out of the way, so it is never overwritten silently.
  static void move_aside(const std::filesystem::path& path, const std::string& why);

 private:
  void write_q(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);
  void note_save_locked(const char* what, const std::string& error) QBEAM_REQUIRES(mutex_);
  void mark_unsaved_locked(const char* what, const std::string& why) QBEAM_REQUIRES(mutex_);

  const std::filesystem::path dir_;
  const double reserve_bytes_;
  Mutex q_writers_;      ///< orders writers of q.json
  mutable Mutex mutex_;  ///< guards health_
  PersistenceHealth health_ QBEAM_GUARDED_BY(mutex_);
};

}  // namespace qbeam::daemon
