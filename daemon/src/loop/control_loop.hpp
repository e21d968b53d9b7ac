#pragma once
/// @file The real-time control loop: read → commands → update → write → telemetry, every period.
/// Everything here runs on the loop's thread alone, after construction; the other threads reach
/// the loop only through its LoopHandle (loop_handle.hpp), which is the boundary.

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <string_view>

#include "common/mode.hpp"
#include "loop/command.hpp"
#include "loop/identification_run.hpp"
#include "loop/placement.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/pid_controller.hpp"
#include "qbeam/core/policy.hpp"
#include "qbeam/core/trial_learner.hpp"
#include "rt/latency_histogram.hpp"
#include "rt/loop_thread.hpp"
#include "rt/seqlock.hpp"
#include "rt/spsc_ring.hpp"

namespace qbeam::daemon {

/// One period, as the loop saw it.
struct TelemetrySample {
  std::uint64_t sequence = 0;
  double time_s = 0.0;  ///< plant time
  double position_m = 0.0;
  double velocity_m_s = 0.0;
  double angle_rad = 0.0;   ///< commanded
  double setpoint_m = 0.0;  ///< the active controller's
  Mode mode = Mode::kIdle;
  std::int32_t trial = -1;  ///< 0-based, while learning
  std::int32_t iteration = 0;
};

/// How one learning trial ended.
struct TrialSummary {
  std::int32_t trial = 0;  ///< 0-based within the session
  std::int32_t iterations = 0;
  TrialEnd ended = TrialEnd::kRunning;
  double trial_return = 0.0;
  double start_m = 0.0;
};

/// Wake-ups in 1 µs buckets up to 10 ms, as `cyclictest -h 10000` keeps them, so the tail's
/// p99.9 and maximum are numbers, not "over range".
inline constexpr std::size_t kWakeupBuckets = 10000;
/// A period's work, 1 µs buckets up to 1 ms.
inline constexpr std::size_t kComputeBuckets = 1000;

/// What other threads may read about the loop, republished every few periods.
struct LoopStatus {
  Mode mode = Mode::kIdle;
  std::uint64_t periods = 0;
  std::uint64_t overruns = 0;        ///< periods whose work ended after the next deadline
  std::uint64_t missed_periods = 0;  ///< periods skipped to catch up after an overrun
  std::uint64_t rejected_commands = 0;
  std::uint64_t applied_commands = 0;
  std::uint64_t applied_ticket = 0;  ///< the ticket of the newest command applied (or refused)
  std::uint64_t q_updates = 0;
  std::uint64_t telemetry_drops = 0;       ///< samples the housekeeping ring had no room for
  std::uint64_t trials_settled_total = 0;  ///< since start, over every session
  std::uint64_t trials_max_iterations_total = 0;
  Fault fault = Fault::kNone;
  std::int32_t trial = -1;  ///< current trial, 0-based; -1 when not learning
  std::int32_t trials = 0;  ///< of the running (or last) session
  std::int32_t iteration = 0;
  std::int32_t settled_trials = 0;
  std::int32_t sessions_completed = 0;
  std::int32_t sessions_started = 0;
  std::int32_t max_iterations = 0;     ///< of the running (or last) session
  std::int32_t settle_iterations = 0;  ///< of the running (or last) session
  bool has_tabular = false;
  PlacementState placement = PlacementState::kNone;
  std::int32_t placement_attempt = 0;  ///< 1-based, of learn.placement_attempts
  double placement_target_m = 0.0;     ///< the start being placed
  double placement_elapsed_s = 0.0;    ///< of this attempt (or of the wait)
  bool placement_levelled = false;     ///< paused, the baseline failed: the beam held level
  bool has_network = false;
  bool plant_ready = true;  ///< the plant can be controlled (a rig: linked and reporting)
  double position_m = 0.0;
  double angle_rad = 0.0;  ///< commanded in the newest period
  /// The plant took the newest period's command whole (a rig: the servo message went out to the
  /// port); false while it is still to be sent again.
  bool angle_delivered = true;
  double manual_angle_rad = 0.0;
  double setpoint_m = 0.0;               ///< of the baselines
  double wall_period_s = 0.0;            ///< 0 until run(); an identification's own while it runs
  std::int32_t identification_rows = 0;  ///< recorded so far by the running (or last) one
  std::int32_t identification_periods = 0;  ///< of the running (or last) identification
  std::int32_t identifications_started = 0;
  // The external agent (docs/AGENTS.md), totals since the daemon started.
  AgentClock agent_clock = AgentClock::kRealTime;  ///< of the agent connected (or the last)
  AgentEnd agent_end = AgentEnd::kRunning;         ///< how its newest episode (or control) ended
  std::uint64_t agent_episodes = 0;
  std::uint64_t agent_actions = 0;  ///< applied, fresh or late
  std::uint64_t agent_late_actions = 0;
  std::uint64_t agent_deadline_misses = 0;  ///< periods of an episode without an action
  std::uint64_t agent_fallbacks = 0;        ///< times agent.deadline_misses handed the ball over
  std::int32_t agent_deadline_periods = 0;  ///< agent.deadline_misses of the agent connected
};

/// The loop's timing, as cyclictest reports it. Published on its own, about once a second (and
/// when run() ends): at 44 KB it would make every status snapshot fifty times larger.
struct LoopLatency {
  rt::LatencyHistogram<kWakeupBuckets> wakeup;    ///< deadline → wake
  rt::LatencyHistogram<kComputeBuckets> compute;  ///< wake → work done
};

/// The loop. Construct it, load its state, attach its one LoopHandle; then run() (or step())
/// belongs to the real-time thread alone. Every buffer is sized here: after construction nothing
/// the loop calls allocates, frees, locks, logs or blocks.
class ControlLoop {
 public:
  ControlLoop(const ExperimentConfig& config, std::unique_ptr<Plant> plant);
  ControlLoop(const ControlLoop&) = delete;
  ControlLoop& operator=(const ControlLoop&) = delete;
  ControlLoop(ControlLoop&&) = delete;
  ControlLoop& operator=(ControlLoop&&) = delete;
  /// After the loop's thread ended: frees what is installed, queued or retired.
  ~ControlLoop();

  /// Replaces Q and visit counts before the loop starts (loaded state). Not while running.
  void load_state(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);

  // --- the loop's thread ---
  /// One period's work, on the loop's thread (rt::loop_thread). @note Real-time safe.
  void step() QBEAM_REQUIRES(rt::loop_thread);
  /// Runs step() on a fixed grid of `wall_period_s` (clock_nanosleep, absolute deadlines) until
  /// LoopHandle::request_stop(); after an overrun the missed periods are skipped, not made up.
  /// The calling thread takes rt::loop_thread for the run.
  void run(double wall_period_s) QBEAM_EXCLUDES(rt::loop_thread);

  // --- fixed at construction: any thread ---
  [[nodiscard]] const LearningSpace& space() const { return space_; }
  [[nodiscard]] const ExperimentConfig& config() const { return config_; }

 private:
  void apply(const Command& command) QBEAM_REQUIRES(rt::loop_thread);
  void start_learning(const cmd::StartLearning& command) QBEAM_REQUIRES(rt::loop_thread);
  void start_identification(IdentificationRun* run) QBEAM_REQUIRES(rt::loop_thread);
  /// Ends the running identification (if any): the run goes back on the retired ring, the period
  /// back to the configuration's, the mode to idle (unless safe was just latched).
  /// `resume`: back to the mode before the record (a stop, a whole record); false when a mode or
  /// safe follows at once.
  void end_identification(IdentificationEnd how, Fault fault = Fault::kNone, bool resume = true)
      QBEAM_REQUIRES(rt::loop_thread);
  /// The wall period of `period_s` of plant time (the sim speed is the configured ratio).
  void set_wall_period(double period_s) QBEAM_REQUIRES(rt::loop_thread);
  void replace_q(const cmd::ReplaceQ& command) QBEAM_REQUIRES(rt::loop_thread);
  void set_mode(Mode mode) QBEAM_REQUIRES(rt::loop_thread);
  void enter_safe(Fault fault) QBEAM_REQUIRES(rt::loop_thread);
  double update_learning(const Observation& obs) QBEAM_REQUIRES(rt::loop_thread);
  void begin_trial() QBEAM_REQUIRES(rt::loop_thread);
  /// Starts the trial whose placement is done, from where the ball is.
  void start_trial(double position_m) QBEAM_REQUIRES(rt::loop_thread);
  /// One period of placement (learn.placement, placement.hpp): the angle to write.
  double update_placement(const Observation& obs) QBEAM_REQUIRES(rt::loop_thread);
  /// The status's copy of the placement's.
  void show_placement() QBEAM_REQUIRES(rt::loop_thread);
  // The external agent (control_loop_agent.cpp).
  void start_agent(const cmd::StartAgent& command) QBEAM_REQUIRES(rt::loop_thread);
  /// Mode agent's period: the newest action (real time), the episode's bookkeeping on `obs`, the
  /// observation published; the angle to write.
  double update_agent(const Observation& obs) QBEAM_REQUIRES(rt::loop_thread);
  /// An action (or reset) not applied before. `before_read`: lock-step, ahead of the period's read.
  void take_agent_action(const AgentAction& action, bool before_read)
      QBEAM_REQUIRES(rt::loop_thread);
  void begin_agent_episode(const AgentAction& reset, bool before_read)
      QBEAM_REQUIRES(rt::loop_thread);
  void publish_agent(const Observation& obs, double angle_rad) QBEAM_REQUIRES(rt::loop_thread);
  /// The loop leaves mode agent for `next`: the agent is told (kLeft, unless the episode's end
  /// says more).
  void leave_agent(Mode next) QBEAM_REQUIRES(rt::loop_thread);
  /// Lock-step: waits up to 10 ms for the agent's next action and runs its period; without one,
  /// applies the commands posted meanwhile.
  void lockstep_once() QBEAM_REQUIRES(rt::loop_thread);
  [[nodiscard]] bool lockstep() const QBEAM_REQUIRES(rt::loop_thread) {
    return state_.mode == Mode::kAgent && external_.clock == AgentClock::kLockStep;
  }
  /// Applies the commands queued (the start of step(), and lock-step while the agent thinks);
  /// whether any was.
  bool apply_commands() QBEAM_REQUIRES(rt::loop_thread);
  void publish_q() QBEAM_REQUIRES(rt::loop_thread);
  void publish_status() QBEAM_REQUIRES(rt::loop_thread);
  /// Hands an object the loop no longer uses back to housekeeping, which frees it.
  void retire(const CommandBody& carrier) QBEAM_REQUIRES(rt::loop_thread);

  ExperimentConfig config_;
  std::unique_ptr<Plant> plant_;
  LearningSpace space_;
  QAgent agent_;
  TrialLearner learner_;
  StateEstimator estimator_;
  Rng starts_;
  PidController pid_;
  LqrController lqr_;
  BallPlacement placement_;  ///< steers with lqr_
  TabularController* tabular_ = nullptr;
  NetworkController* network_ = nullptr;
  IdentificationRun* identification_ = nullptr;  ///< while mode is identify
  Mode before_identification_ = Mode::kIdle;     ///< what a stopped or whole record returns to

  /// The agent connected: its settings (cmd::StartAgent) and its episode.
  struct ExternalAgent {
    AgentClock clock = AgentClock::kRealTime;
    bool settle_ends = true;
    bool end_stops_end = true;
    int max_iterations = 0;
    int deadline_misses = 5;
    Mode fallback = Mode::kLqr;
    std::uint64_t applied_sequence = 0;  ///< of the newest action taken
    bool in_episode = false;             ///< between a reset and the episode's end
    bool placing = false;                ///< the reset's placement is carrying the ball (a rig)
    bool skip_observation = false;       ///< this period's reading is from before the reset
    bool fresh = false;                  ///< this period took an action
    int iteration = -1;                  ///< of the episode's observations (the reset's is 0)
    int goal_run = 0;
    int misses_in_row = 0;
    double angle_rad = 0.0;          ///< the newest action's, clamped: written each period
    double in_effect_rad = 0.0;      ///< written last period: what this reading is the outcome of
    double before_effect_rad = 0.0;  ///< written the period before
    double reward = 0.0;
    AgentEnd end = AgentEnd::kRunning;
    std::uint64_t actions = 0;  ///< since it connected
    std::uint64_t late = 0;
    std::uint64_t misses = 0;
  };
  ExternalAgent external_;
  AgentChannel agent_channel_;
  Rng agent_starts_;  ///< the agent's random starts (reseeded by a reset's seed)

  LoopStatus state_;  ///< owned by the loop; copied out through status_
  rt::Seqlock<LoopStatus> status_;
  double period_s_;
  double wall_per_plant_s_ = 1.0;       ///< run()'s wall period over the configured period
  std::int64_t period_ns_ = 0;          ///< run()'s grid now (an identification changes it)
  std::int64_t wakeup_late_ns_ = 0;     ///< this period's wake after its deadline (run())
  std::uint64_t publish_every_ = 16;    ///< periods between status snapshots (about 16 ms)
  std::uint64_t latency_every_ = 1000;  ///< periods between latency snapshots (about 1 s)
  std::uint64_t sequence_ = 0;
  std::int32_t session_trials_ = 0;
  std::int32_t schedule_from_ = 0;  ///< cmd::StartLearning::schedule_from of this session
  std::int32_t sample_trial_ = -1;  ///< trial and iteration the period's telemetry belongs to
  std::int32_t sample_iteration_ = 0;
  double trial_start_m_ = 0.0;
  TrialSummary pending_summary_;
  bool have_pending_summary_ = false;
  bool trial_pending_ = false;  ///< a session started this period: its first trial begins after it
  LoopLatency latency_;         ///< the loop's own; copied out through latency_out_
  rt::Seqlock<LoopLatency> latency_out_;

  // The rings, each end held by one thread: the loop pops commands and pushes the rest; the
  // LoopHandle holds the other ends.
  using CommandRing = rt::SpscRing<Command, 256>;
  using TelemetryRing = rt::SpscRing<TelemetrySample, 8192>;
  using TrialRing = rt::SpscRing<TrialSummary, 1024>;
  using RetiredRing = rt::SpscRing<Command, 64>;
  CommandRing commands_;
  TelemetryRing telemetry_;
  TrialRing trials_;
  RetiredRing retired_;
  CommandRing::Consumer commands_in_{commands_.consumer()};
  TelemetryRing::Producer telemetry_out_{telemetry_.producer()};
  TrialRing::Producer trials_out_{trials_.producer()};
  RetiredRing::Producer retired_out_{retired_.producer()};

  // Q snapshot: Q's words, then the visit counts', in row-major order.
  rt::SeqlockArray q_out_;

  std::atomic<bool> stop_{false};
  std::atomic<std::int64_t> heartbeat_ns_{0};
  std::atomic<bool> attached_{false};  ///< a LoopHandle exists

  friend class LoopHandle;
};

}  // namespace qbeam::daemon
