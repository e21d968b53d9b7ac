#pragma once
/// @file The record of learning sessions and their trials: trials/sessions.json, trials/index.csv
/// and one CSV per trial, carried on across restarts; and the rows of the trial that runs.

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "loop/control_loop.hpp"
#include "qbeam/core/thread_safety.hpp"
#include "supervisor/state_store.hpp"

namespace qbeam::daemon {

enum class SessionState : std::uint8_t { kPending, kRunning, kCompleted, kStopped, kRejected };
constexpr std::array<std::string_view, 5> kSessionStateNames{"pending", "running", "completed",
                                                             "stopped", "rejected"};

/// One learning session, as the API lists it.
struct SessionRecord {
  int id = 0;
  SessionState state = SessionState::kPending;
  int trials = 0;  ///< requested
  std::uint64_t seed = 0;
  int max_iterations = 0;
  int settle_iterations = 0;
  std::string started_at;  ///< UTC, ISO 8601
  int ended_trials = 0;
  int settled_trials = 0;
  std::uint64_t ordinal = 0;  ///< the loop's sessions_started once it runs
  int completed_before = 0;   ///< the loop's sessions_completed when it was posted
  /// learn.until=gate: which round of learning until the gate passes this session is, the fresh
  /// Q tables before it and the trials of the rounds before it (1, 0, 0 with learn.until=trials).
  int round = 1;
  int restarts = 0;
  int rounds_trials = 0;
  /// Once it completed: one sentence of what came of it ("the network drives after 2 rounds
  /// (40 trials)", "… learning goes on in round 3", "… the cap was reached: lqr holds the ball").
  std::string outcome;

  /// Pending or running: a new session must wait.
  [[nodiscard]] bool open() const {
    return state == SessionState::kPending || state == SessionState::kRunning;
  }
};

/// One ended trial, as trials/index.csv records it.
struct TrialRecord {
  std::string id;  ///< sNNNN-tNNNN, also its CSV's name
  int session = 0;
  int trial = 0;  ///< 1-based
  int iterations = 0;
  std::string ended;
  double trial_return = 0.0;
  double start_cm = 0.0;
};

nlohmann::json session_json(const SessionRecord& session);
nlohmann::json trial_json(const TrialRecord& trial);

class SessionLog {
 public:
  /// `keep_files`: trial CSVs kept on disk (serve.trial_logs_keep; 0 = all).
  SessionLog(StateStore& store, int keep_files) : store_(store), keep_files_(keep_files) {}

  /// trials/index.csv and trials/sessions.json, so that session and trial numbers carry on
  /// across restarts and the API lists earlier trials. A file that does not load is moved aside.
  void load();

  // --- the housekeeping thread ---
  /// The CSV rows of the trials these samples belong to.
  void add_samples(std::span<const TelemetrySample> samples);
  /// A trial ended: its CSV and the index (atomic, unless the logs are paused for space), and
  /// the session's counts. `loop_trials` names the session's size for a session the API did not
  /// start.
  void record_trial(const TrialSummary& trial, int loop_trials);

  // --- any thread ---
  /// Runs `change` on the newest session under the log's lock (nullptr when there is none); when
  /// it returns true sessions.json is written. Returns what `change` returned.
  bool update_last(const std::function<bool(SessionRecord*)>& change);
  /// Appends `record` (its id assigned) as the newest session and drops the rows of the previous
  /// one. `check` runs first under the same lock with the newest session (nullptr when there is
  /// none) and the record to append, which it may complete; when it throws nothing is appended.
  SessionRecord open(
      SessionRecord record,
      const std::function<void(const SessionRecord* last, SessionRecord& next)>& check);
  [[nodiscard]] std::optional<SessionRecord> last() const;
  [[nodiscard]] std::vector<SessionRecord> sessions() const;
  /// Ended trials [offset, offset + limit) and how many there are.
  [[nodiscard]] std::pair<std::vector<TrialRecord>, std::size_t> trials(std::size_t offset,
                                                                        std::size_t limit) const;
  [[nodiscard]] std::optional<TrialRecord> find_trial(const std::string& id) const;
  /// The newest session with its ended trials, read together (one lock: they agree).
  [[nodiscard]] std::optional<std::pair<SessionRecord, std::vector<TrialRecord>>> last_with_trials()
      const;
  /// The CSV of trial `id`: the rows so far when it is the one that runs (trial 0-based
  /// `running_trial` of the newest session), else its file; nothing when there is neither.
  [[nodiscard]] std::optional<std::string> csv(const std::string& id, int running_trial) const;

 private:
  void write_sessions_locked() QBEAM_REQUIRES(mutex_);
  /// Deletes the oldest trial CSVs beyond keep_files_ (the housekeeping thread).
  void prune_logs();

  StateStore& store_;
  mutable Mutex mutex_;
  std::vector<SessionRecord> sessions_ QBEAM_GUARDED_BY(mutex_);
  std::vector<TrialRecord> trials_ QBEAM_GUARDED_BY(mutex_);
  std::map<std::int32_t, std::string> rows_
      QBEAM_GUARDED_BY(mutex_);  ///< samples of trials not yet ended
  std::string index_ QBEAM_GUARDED_BY(mutex_);
  const int keep_files_ = 0;         ///< fixed at construction
  std::deque<std::string> on_disk_;  ///< trial CSV names, oldest first; the housekeeping thread's
  bool listed_ = false;              ///< on_disk_ read from the directory
  bool pruned_said_ = false;
};

}  // namespace qbeam::daemon
