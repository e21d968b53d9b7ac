#pragma once
/// @file Everything off the real-time loop: the housekeeping tick (history, trial logs, sessions,
/// persistence, sd_notify) and the REST backend, sharing one state under one mutex that the loop
/// never takes.

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "control_loop.hpp"
#include "qbeam/api/backend.hpp"
#include "rig/calibration.hpp"
#include "serve.hpp"

namespace qbeam::daemon {

/// One learning session, as the API lists it.
struct SessionRecord {
  int id = 0;
  std::string state;  ///< pending, running, completed, stopped, rejected
  int trials = 0;     ///< requested
  std::uint64_t seed = 0;
  int max_iterations = 0;
  int settle_iterations = 0;
  std::string started_at;  ///< UTC, ISO 8601
  int ended_trials = 0;
  int settled_trials = 0;
  std::uint64_t ordinal = 0;  ///< the loop's sessions_started once it runs
  int completed_before = 0;   ///< the loop's sessions_completed when it was posted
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

/// What a session is asked to do; zero fields take the configured defaults.
struct SessionRequest {
  int trials = 0;
  int max_iterations = 0;
  int settle_iterations = 0;
  std::uint64_t seed = 0;
  /// false: learn even though the state directory cannot be written (what it learns is lost at
  /// exit).
  bool save = true;
};

/// What the daemon could not save, as status.persistence reports it.
struct PersistenceHealth {
  std::uint64_t failures = 0;     ///< failed writes since start
  std::string failing_since;      ///< UTC, since the oldest item still unsaved failed
  std::string last_error;         ///< the newest failure's sentence
  std::set<std::string> unsaved;  ///< q, network, sessions, trial_logs: their last write failed
  bool logs_paused = false;       ///< trial logs skipped: free space below the reserve
  bool writable = true;           ///< the state directory took a test write at start
};

/// Now, UTC, ISO 8601 to the second.
std::string utc_timestamp();

/// The body of POST /api/v1/trials; throws api::ApiError 400 naming the field.
SessionRequest parse_session_request(const nlohmann::json& request);

class Supervisor final : public api::Backend {
 public:
  Supervisor(ControlLoop& loop, const ServeConfig& config);

  // --- the housekeeping thread ---
  /// Loads q.json, network.json and the trial index; a file that does not load is moved aside.
  void load_saved_state();
  /// Drains the loop's rings, follows sessions, persists, frees retired objects, feeds sd_notify.
  void tick(std::int64_t now_ns, double wall_period_s);
  /// Persists Q and the network (at shutdown, after the loop stopped).
  void persist_all();
  /// Ends waits of telemetry readers and refuses commands from then on (503 shutting_down), so
  /// that nothing moves the beam once shutdown has levelled it.
  void shut_down();
  void set_realtime(bool realtime) { realtime_ = realtime; }
  /// The PM QoS request (/dev/cpu_dma_latency): held at `latency_us`, or why not. Before the API
  /// starts.
  void set_pm_qos(bool held, int latency_us, std::string why_not) {
    pm_qos_held_ = held;
    pm_qos_latency_us_ = latency_us;
    pm_qos_error_ = std::move(why_not);
  }
  /// Enters `mode` (learn: a session of learn.trials) at the first tick the plant is ready.
  void start_when_ready(Mode mode) { pending_start_ = mode; }
  /// The calibration the plant started with; `saved`: from calibration.json, else the default.
  void set_calibration_state(const Calibration& calibration, bool saved);
  /// The state directory refused the test write at start (`error`): learning sessions are
  /// refused (409 state_unwritable) unless a request says to learn without saving.
  void set_state_unwritable(const std::string& error);

  /// Starts a learning session (the API's POST /trials, and serve.start_mode=learn); waits until
  /// the loop runs it. Throws api::ApiError when it cannot.
  nlohmann::json start_session(const SessionRequest& request);

  // --- api::Backend (server threads) ---
  nlohmann::json status() override;
  nlohmann::json config() override;
  nlohmann::json patch_config(const nlohmann::json& changes) override;
  nlohmann::json start_trials(const nlohmann::json& request) override;
  nlohmann::json stop_trials() override;
  nlohmann::json trials(std::size_t offset, std::size_t limit) override;
  nlohmann::json trial(const std::string& id) override;
  std::string trial_csv(const std::string& id) override;
  nlohmann::json q() override;
  nlohmann::json put_q(const nlohmann::json& table) override;
  nlohmann::json delete_q() override;
  nlohmann::json policy() override;
  nlohmann::json train_network() override;
  nlohmann::json network() override;
  nlohmann::json put_network(const nlohmann::json& document) override;
  nlohmann::json evaluate(const nlohmann::json& request) override;
  nlohmann::json calibration() override;
  nlohmann::json put_calibration(const nlohmann::json& document) override;
  nlohmann::json set_mode(const nlohmann::json& request) override;
  nlohmann::json estop() override;
  nlohmann::json reset_fault() override;
  std::vector<api::TelemetryEvent> telemetry(std::optional<std::uint64_t> after, std::size_t limit,
                                             std::chrono::milliseconds wait) override;
  std::uint64_t newest_sequence() override;
  void write_metrics(api::MetricsWriter& out) override;

 private:
  struct Transition {
    int state;
    int action;
    double reward;
    int next_state;
  };

  // housekeeping
  void drain();
  void take_samples(std::vector<TelemetrySample>& samples);
  void record_trial(const TrialSummary& trial);
  void follow_sessions(const LoopStatus& status);
  /// Whether the running session has ended without completing (the loop left learning).
  [[nodiscard]] bool stopped_now_locked(const LoopStatus& status) const;
  /// Once the loop left learning without completing the session: persists Q, then marks the
  /// session stopped. Any thread.
  void note_stopped(const LoopStatus& status);
  void finish_session(const LoopStatus& status);
  void record_transition(const TelemetrySample& sample);
  void refine_with_model(Eigen::MatrixXd& q, Eigen::MatrixXi& visits);
  void notify(const LoopStatus& status, std::int64_t now, double wall_period_s);
  void start_pending(const LoopStatus& status);
  void write_sessions_locked();
  void load_trial_index();
  std::optional<Mlp> load_network();
  /// q.json from the loop's newest Q (trial ends, session ends, shutdown).
  void persist_learning();
  /// q.json from this table (a refined or uploaded one).
  void persist_q(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);
  void write_q_file(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);
  /// Writes `text` to `path` atomically and records the outcome for `what` in the persistence
  /// health; false (logged) when it failed. Not under mutex_.
  bool save(const std::filesystem::path& path, const std::string& text, const char* what);
  /// Records a write of `what`: `error` empty for success. Under mutex_.
  void note_save_locked(const char* what, const std::string& error);
  /// `what` is not on disk, for `why` (a failed write, or logs paused for space). Under mutex_.
  void mark_unsaved_locked(const char* what, const std::string& why);
  /// Whether the trial logs may take more space: false (and logged once) below the reserve.
  bool room_for_logs();
  [[nodiscard]] nlohmann::json persistence_json_locked() const;
  void persist_network(const std::string& document);
  void set_network(const Mlp& network, std::string document);

  // server side
  /// 503 shutting_down once shut_down() was called.
  void refuse_when_closing() const;
  /// Posts a command (after shutdown only an e-stop); its ticket. 503 when the loop's queue is
  /// full.
  std::uint64_t post(const Command& command);
  /// Polls the loop's status until `done` holds; false after max(2 s, 4 periods).
  bool wait_for(const std::function<bool(const LoopStatus&)>& done) const;
  /// The first status that shows the command with `ticket` applied; nothing on timeout.
  [[nodiscard]] std::optional<LoopStatus> wait_applied(std::uint64_t ticket) const;
  void refuse_while_learning(const char* what) const;
  /// 409 naming why the plant cannot be controlled (the rig's link), when it cannot.
  void refuse_unless_plant_ready(const char* what) const;
  /// The loop's Q as last published, with its visit counts and publication number.
  struct QSnapshot {
    Eigen::MatrixXd q;
    Eigen::MatrixXi visits;
    std::uint64_t version = 0;
  };
  [[nodiscard]] QSnapshot q_snapshot() const;
  /// Polls until the loop publishes a Q newer than `version`; nothing on timeout.
  [[nodiscard]] std::optional<QSnapshot> wait_for_q_after(std::uint64_t version) const;
  [[nodiscard]] static nlohmann::json session_json(const SessionRecord& session);
  [[nodiscard]] std::optional<std::string> trial_rows(const std::string& id);

  ControlLoop& loop_;
  /// The configuration as the daemon started: what PATCH /config cannot change, read by any
  /// thread without the mutex (config_ below is replaced whole under it).
  const ServeConfig fixed_;
  const std::filesystem::path state_dir_;
  const std::int64_t started_ns_;
  bool realtime_ = false;
  bool pm_qos_held_ = false;
  int pm_qos_latency_us_ = -1;
  std::string pm_qos_error_;
  std::atomic<bool> closing_{false};  ///< shut_down() was called

  std::mutex persist_mutex_;  ///< orders writers of q.json; never taken by the loop
  mutable std::mutex mutex_;  ///< guards everything below; never taken by the loop
  std::condition_variable telemetry_cv_;
  ServeConfig config_;  ///< the runtime keys change through PATCH /config
  std::deque<TelemetrySample> history_;
  std::uint64_t newest_sequence_ = 0;
  bool shutting_down_ = false;
  std::vector<SessionRecord> sessions_;
  std::vector<TrialRecord> trials_;
  std::map<std::int32_t, std::string> trial_rows_;  ///< samples of trials not yet ended
  std::optional<Mlp> network_;
  std::string network_document_;  ///< served as is, so download → upload → download is identical
  std::uint64_t sessions_posted_ = 0;
  Calibration calibration_;
  bool calibration_saved_ = false;
  PersistenceHealth persistence_;

  // housekeeping thread only
  std::vector<Transition> transitions_;
  TelemetrySample previous_;
  bool have_previous_ = false;
  double angle_before_previous_ = 0.0;
  int completed_seen_ = 0;
  bool ready_ = false;
  bool watchdog_ = false;
  std::uint64_t watchdog_usec_ = 0;
  std::int64_t last_ping_ = 0;
  std::string last_status_line_;  ///< the newest STATUS= sent
  Fault last_fault_ = Fault::kNone;
  std::optional<Mode> pending_start_;
  bool waiting_logged_ = false;
  std::int64_t last_progress_ = 0;
  std::string index_;
};

}  // namespace qbeam::daemon
