#pragma once
/// @file Learning sessions from start to end: starting one (the API, serve.start_mode), following
/// it through the loop's status, saving Q at every trial end and stop, and when it completes,
/// the model refinement, the policy and network fit and the after-learning mode, on a worker
/// thread of its own so that housekeeping keeps draining the loop and feeding the watchdog.

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>

#include "loop/loop_handle.hpp"
#include "qbeam/core/thread_safety.hpp"
#include "supervisor/gate.hpp"
#include "supervisor/model_refiner.hpp"
#include "supervisor/network_slot.hpp"
#include "supervisor/refusal.hpp"
#include "supervisor/runtime_config.hpp"
#include "supervisor/session_log.hpp"
#include "supervisor/state_store.hpp"

namespace qbeam::daemon {

/// What a session is asked to do; zero fields take the configured defaults.
struct SessionRequest {
  int trials = 0;
  int max_iterations = 0;
  int settle_iterations = 0;
  std::uint64_t seed = 0;
  /// false: learn even though the state directory cannot be written (what it learns is lost at
  /// exit).
  bool save = true;
  /// learn.until=gate: the round this session is (1: the first), the fresh Q tables before it,
  /// and the trials of the rounds before it; `fresh_q` empties Q first.
  int round = 1;
  int restarts = 0;
  int rounds_trials = 0;
  bool fresh_q = false;
  /// The trials the current Q learned in before this round: exploration goes on from there
  /// (cmd::StartLearning::schedule_from); 0 for a session a person starts, and after a fresh Q.
  int schedule_from = 0;
};

/// "network fitted (RMSE … deg)", and the refinement's validation returns when it ran: the log's
/// line for a network learned at the end of a session or from a loaded Q.
std::string network_fit_text(const PolicyNetwork& learned);

/// The seed of a session asked for without one: run.seed for the daemon's first session (1 if it
/// is 0), a seed derived from run.seed and the session's ordinal for later ones. Every session
/// is seeded, so the seed it reports reproduces it (POST /trials with that seed, from the same Q).
std::uint64_t session_seed(std::uint64_t run_seed, std::uint64_t ordinal);

/// Why the plant cannot be controlled now, as a sentence; empty when it can.
std::string plant_not_ready_reason(const LoopHandle& loop);

/// What refuses a learning session and an identification alike (`what`: "learning",
/// "identification"; `doing`: "learning", "identifying"): safe latched, the plant not ready, the
/// daemon closing. Throws Refused.
void refuse_unless_drivable(const LoopHandle& loop, const LoopStatus& status,
                            const std::atomic<bool>& closing, const std::string& what,
                            const std::string& doing);

class LearningSessions {
 public:
  LearningSessions(LoopHandle& loop, SessionLog& log, StateStore& store, NetworkSlot& network,
                   ModelRefiner& refiner, RuntimeConfig& config, const std::atomic<bool>& closing);
  LearningSessions(const LearningSessions&) = delete;
  LearningSessions& operator=(const LearningSessions&) = delete;
  LearningSessions(LearningSessions&&) = delete;
  LearningSessions& operator=(LearningSessions&&) = delete;
  ~LearningSessions();

  enum class Wait : std::uint8_t { kUntilRunning, kNo };
  /// The gate's newest verdict (none before a session ended with serve.gate on).
  [[nodiscard]] std::optional<GateVerdict> gate() const { return gate_.get(); }
  void forget_gate(std::string_view controller) { gate_.forget(controller); }
  void record_gate(GateTest test) { gate_.replace(std::move(test)); }
  /// serve.after_learning if its controller passes the gate (or the gate is off), else
  /// serve.gate_fallback; the verdict is kept for status and, with `log_verdict`, logged (a
  /// session's end logs it once it knows what comes of it).
  Mode gated_mode(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits, const Mlp& fitted,
                  bool log_verdict = true);
  /// A mode asked for from outside (PUT /mode): `post` posts its command and returns the ticket.
  /// A session's end never overrides a mode asked for after the session was started: what a
  /// person or script asked last holds (the gate's verdict says it was overridden).
  std::uint64_t post_asked_mode(Mode mode, const std::function<std::uint64_t()>& post);
  /// The loop completed a session whose end (model refinement, policy, network fit and
  /// refinement, gate) is still being worked out: what it installs would replace an upload.
  [[nodiscard]] bool finishing() const;
  /// Starts a session. kUntilRunning (the API) returns once the loop runs it; kNo (housekeeping)
  /// returns it pending, and follow() records whether the loop ran it. Throws Refused.
  SessionRecord start(const SessionRequest& request, Wait wait);
  /// The housekeeping thread, each tick: a pending session the loop took (or refused), a
  /// completed one (finished on the worker), one that stopped.
  void follow(const LoopStatus& status);
  /// A trial ended: Q on disk first, then the records that say so.
  void record_trial(const TrialSummary& trial);
  /// Once the loop left learning without completing the session: Q saved, then the session
  /// marked stopped. Any thread.
  void note_stopped(const LoopStatus& status);
  /// q.json from the loop's newest Q.
  void save_learning();
  /// At shutdown, after the loop stopped: waits for the worker, saves Q and the network, marks a
  /// running session stopped.
  void persist_all();

 private:
  /// Records what the loop did with the pending session: running, or rejected once the loop
  /// applied its command without starting it.
  void promote(const LoopStatus& status);
  void finish(LoopStatus status);
  /// What a completed session's gate means for what follows: the mode, another round (with
  /// learn.until=gate), and the sentence that says so.
  struct EndOfRound {
    Mode mode = Mode::kIdle;
    Mode fallback = Mode::kIdle;
    bool next_round = false;
    std::string outcome;
  };
  EndOfRound end_of_round(const SessionRecord& current, Mode gated);
  /// learn.until=gate: the next round of `current`'s learning, pending for housekeeping to follow
  /// (a fresh Q every learn.restart_rounds rounds); refused, the fallback holds the ball.
  void start_next_round(const SessionRecord& current, Mode fallback);

  LoopHandle& loop_;
  SessionLog& log_;
  StateStore& store_;
  NetworkSlot& network_;
  ModelRefiner& refiner_;
  RuntimeConfig& config_;
  const std::atomic<bool>& closing_;
  Mutex starts_;                      ///< orders start(): one session is opened at a time
  std::uint64_t pending_ticket_ = 0;  ///< the newest session's command; under the log's lock
  Mutex asked_;                       ///< orders post_asked_mode() against a session's end
  std::uint64_t asked_ticket_ QBEAM_GUARDED_BY(asked_) =
      0;  ///< the newest asked mode's command; under asked_
  Mode asked_mode_ QBEAM_GUARDED_BY(asked_) = Mode::kIdle;  ///< under asked_
  int completed_seen_ = 0;                                  ///< housekeeping's
  std::thread worker_;  ///< finishes a completed session; housekeeping's
  GateRecord gate_;
};

}  // namespace qbeam::daemon
