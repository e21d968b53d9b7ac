#pragma once
/// @file The real-time control loop: read → update → write → telemetry → commands, every period.

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string_view>
#include <vector>

#include "plant.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/pid_controller.hpp"
#include "qbeam/core/policy.hpp"
#include "qbeam/core/trial_learner.hpp"
#include "rt/latency_histogram.hpp"
#include "rt/seqlock.hpp"
#include "rt/spsc_ring.hpp"

namespace qbeam::daemon {

enum class Mode : std::uint8_t { kIdle, kLearn, kTabular, kNetwork, kPid, kLqr, kManual, kSafe };
constexpr std::array<std::string_view, 8> kModeNames{"idle", "learn", "tabular", "network",
                                                     "pid",  "lqr",   "manual",  "safe"};
constexpr std::span<const std::string_view> choice_names(Mode) { return kModeNames; }

/// A request into the loop. Plain, so it crosses threads by value.
struct Command {
  enum class Kind : std::uint8_t {
    kSetMode,         ///< mode; refused (counted) for network/tabular with nothing installed
    kSetManualAngle,  ///< value = angle, rad
    kStartLearning,   ///< count = trials; Q is carried over
    kStopLearning,
    kEstop,           ///< latch safe
    kResetFault,      ///< safe → idle
    kInstallTabular,  ///< tabular takes ownership; the old one is retired
    kInstallNetwork,  ///< network takes ownership; the old one is retired
    kReplaceQ,     ///< q (and visits, when given; same shapes) copied into the table; both retired
    kResetQ,       ///< Q and every count to zero; refused while learning
    kSetSetpoint,  ///< value = setpoint, m, for the PID and LQR baselines
  };
  Kind kind = Kind::kSetMode;
  Mode mode = Mode::kIdle;
  double value = 0.0;
  int count = 0;
  /// kStartLearning: 0 keeps the learner's streams; otherwise they restart from this seed.
  std::uint64_t seed = 0;
  int max_iterations = 0;     ///< kStartLearning: 0 keeps the configured value
  int settle_iterations = 0;  ///< kStartLearning: 0 keeps the configured value
  TabularController* tabular = nullptr;
  NetworkController* network = nullptr;
  Eigen::MatrixXd* q = nullptr;
  Eigen::MatrixXi* visits = nullptr;
  /// Set by ControlLoop::post(): 1, 2, 3… in queue order. LoopStatus::applied_ticket says how far
  /// the loop got, so a caller waits for its own command rather than for a value that may already
  /// hold.
  std::uint64_t ticket = 0;
};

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

/// Objects replaced in the loop, freed by the housekeeping thread.
struct Retired {
  TabularController* tabular = nullptr;
  NetworkController* network = nullptr;
  Eigen::MatrixXd* q = nullptr;
  Eigen::MatrixXi* visits = nullptr;
};

inline constexpr std::size_t kHistogramBuckets = 1000;  // 1 µs each, up to 1 ms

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
  bool has_network = false;
  bool plant_ready = true;  ///< the plant can be controlled (a rig: linked and reporting)
  double position_m = 0.0;
  double angle_rad = 0.0;  ///< commanded in the newest period
  /// The plant took the newest period's command whole (a rig: the servo message went out to the
  /// port); false while it is still to be sent again.
  bool angle_delivered = true;
  double manual_angle_rad = 0.0;
  double setpoint_m = 0.0;     ///< of the baselines
  double wall_period_s = 0.0;  ///< 0 until run()
};

/// The loop's timing, as cyclictest reports it. Published on its own, about once a second (and
/// when run() ends): at 8 KB it would make every status snapshot eight times larger.
struct LoopLatency {
  rt::LatencyHistogram<kHistogramBuckets> wakeup;   ///< deadline → wake
  rt::LatencyHistogram<kHistogramBuckets> compute;  ///< wake → work done
};

/// The loop. Construct and hand over objects on any thread; then run() (or step()) belongs to the
/// real-time thread alone. Every buffer is sized here: after construction nothing the loop calls
/// allocates, frees, locks, logs or blocks.
class ControlLoop {
 public:
  ControlLoop(const ExperimentConfig& config, std::unique_ptr<Plant> plant);
  ControlLoop(const ControlLoop&) = delete;
  ControlLoop& operator=(const ControlLoop&) = delete;
  ControlLoop(ControlLoop&&) = delete;
  ControlLoop& operator=(ControlLoop&&) = delete;
  ~ControlLoop();

  // --- real-time side ---
  /// One period's work. @note Real-time safe.
  void step();
  /// Runs step() on a fixed grid of `wall_period_s` (clock_nanosleep, absolute deadlines) until
  /// request_stop(); after an overrun the missed periods are skipped, not made up.
  void run(double wall_period_s);

  // --- any other thread ---
  void request_stop() { stop_.store(true, std::memory_order_release); }
  /// Queues a command; its ticket (see LoopStatus::applied_ticket), or 0 when the queue is full.
  /// Many producers may call it (a mutex orders them; the loop never takes it).
  std::uint64_t post(Command command);
  rt::SpscRing<TelemetrySample, 8192>& telemetry() { return telemetry_; }
  rt::SpscRing<TrialSummary, 1024>& trial_summaries() { return trials_; }
  rt::SpscRing<Retired, 64>& retired() { return retired_; }
  [[nodiscard]] LoopStatus status() const;
  [[nodiscard]] LoopLatency latency() const { return latency_out_.read(); }
  /// The Q table as last published (at every trial end, stop, fault, load or replacement; rows =
  /// states) with its visit counts, always whole; returns its version (publications so far).
  std::uint64_t read_q(Eigen::MatrixXd& q, Eigen::MatrixXi& visits) const;
  /// The same without waiting: kCopied (and `version` updated) when a version newer than
  /// `version` was copied whole, kUnchanged when `version` is current (the outputs untouched),
  /// kBusy when every attempt met a publication in progress (the outputs hold nothing usable).
  rt::ReadOutcome try_read_q(Eigen::MatrixXd& q, Eigen::MatrixXi& visits,
                             std::uint64_t& version) const;
  /// Replaces Q and visit counts before the loop starts (loaded state). Not while running.
  void load_state(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits);
  [[nodiscard]] const LearningSpace& space() const { return space_; }
  [[nodiscard]] const ExperimentConfig& config() const { return config_; }
  /// The plant, for its thread-safe side (describe, set_calibration).
  [[nodiscard]] Plant& plant() { return *plant_; }
  /// Time the loop last finished a period (CLOCK_MONOTONIC ns); the watchdog's heartbeat.
  [[nodiscard]] std::int64_t heartbeat_ns() const {
    return heartbeat_ns_.load(std::memory_order_acquire);
  }

 private:
  void apply(const Command& command);
  void set_mode(Mode mode);
  void enter_safe(Fault fault);
  double update_learning(const Observation& obs);
  void begin_trial();
  void publish_q();
  void publish_status();
  void unpack_q(std::span<const std::uint64_t> words, Eigen::MatrixXd& q,
                Eigen::MatrixXi& visits) const;
  void retire_q(Eigen::MatrixXd* q, Eigen::MatrixXi* visits);
  void retire(TabularController* tabular, NetworkController* network);

  ExperimentConfig config_;
  std::unique_ptr<Plant> plant_;
  LearningSpace space_;
  QAgent agent_;
  TrialLearner learner_;
  StateEstimator estimator_;
  Rng starts_;
  PidController pid_;
  LqrController lqr_;
  TabularController* tabular_ = nullptr;
  NetworkController* network_ = nullptr;

  LoopStatus state_;  ///< owned by the loop; copied out through status_
  rt::Seqlock<LoopStatus> status_;
  double period_s_;
  std::uint64_t publish_every_ = 16;    ///< periods between status snapshots (about 16 ms)
  std::uint64_t latency_every_ = 1000;  ///< periods between latency snapshots (about 1 s)
  std::uint64_t sequence_ = 0;
  std::int32_t session_trials_ = 0;
  std::int32_t sample_trial_ = -1;  ///< trial and iteration the period's telemetry belongs to
  std::int32_t sample_iteration_ = 0;
  double trial_start_m_ = 0.0;
  TrialSummary pending_summary_;
  bool have_pending_summary_ = false;
  bool trial_pending_ = false;  ///< a session started this period: its first trial begins after it
  LoopLatency latency_;         ///< the loop's own; copied out through latency_out_
  rt::Seqlock<LoopLatency> latency_out_;
  std::uint64_t next_ticket_ = 1;  ///< under producers_

  std::mutex producers_;  ///< orders post() callers; never taken by the loop
  rt::SpscRing<Command, 256> commands_;
  rt::SpscRing<TelemetrySample, 8192> telemetry_;
  rt::SpscRing<TrialSummary, 1024> trials_;
  rt::SpscRing<Retired, 64> retired_;

  // Q snapshot: Q's words, then the visit counts', in row-major order.
  rt::SeqlockArray q_out_;

  std::atomic<bool> stop_{false};
  std::atomic<std::int64_t> heartbeat_ns_{0};
};

/// Hands a tabular policy or a network to the loop by pointer (built here, off the loop). What the
/// loop's queue refuses is freed here.
void install_tabular(ControlLoop& loop, TabularPolicy policy);
void install_network(ControlLoop& loop, const Mlp& network);

/// Off the loop: extracts the greedy policy (eq. 9) from Q, fits the network to it (Table 2,
/// step 6), and hands both to the loop by pointer. `fitted` receives the network; returns the
/// fit. Objects the loop's queue refuses are freed here.
FitReport install_learned(ControlLoop& loop, const Eigen::MatrixXd& q,
                          const Eigen::MatrixXi& visits, Mlp& fitted);
/// The same from the loop's latest Q snapshot.
FitReport install_learned(ControlLoop& loop, Mlp& fitted);

}  // namespace qbeam::daemon
