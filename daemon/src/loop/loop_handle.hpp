#pragma once
/// @file The other threads' side of the loop: commands in (with tickets), status, latency, Q and
/// telemetry out. The one boundary type: everything here runs off the loop's thread, and reaches
/// the loop only through its rings and seqlocks, never a lock the loop takes.

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>

#include "loop/command.hpp"
#include "loop/control_loop.hpp"
#include "qbeam/core/experiment.hpp"
#include "qbeam/core/mlp.hpp"
#include "qbeam/core/network_fit.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

class LoopHandle {
 public:
  /// The loop's one handle: a second one throws std::logic_error (each ring has one consumer).
  explicit LoopHandle(ControlLoop& loop);
  LoopHandle(const LoopHandle&) = delete;
  LoopHandle& operator=(const LoopHandle&) = delete;
  LoopHandle(LoopHandle&&) = delete;
  LoopHandle& operator=(LoopHandle&&) = delete;
  ~LoopHandle();

  /// Replaces Q and visit counts before the loop's thread starts (the saved state).
  void load_state(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
    loop_.load_state(q, visits);
  }

  // --- commands: any thread ---
  /// Queues a command; its ticket (see LoopStatus::applied_ticket), or 0 when the queue is full
  /// (what the command carries is then freed). Many threads may call it: a mutex orders them,
  /// and the loop never takes it.
  std::uint64_t post(OwnedCommand command);
  void request_stop() { loop_.stop_.store(true, std::memory_order_release); }

  // --- what the loop publishes: any thread ---
  /// A consistent snapshot (waits out a publication in progress; never the loop's thread).
  [[nodiscard]] LoopStatus status() const { return loop_.status_.read(); }
  [[nodiscard]] LoopLatency latency() const { return loop_.latency_out_.read(); }
  /// Publications so far of the status, the latency and Q: what a rendered copy is keyed on.
  [[nodiscard]] std::uint64_t status_version() const { return loop_.status_.version(); }
  [[nodiscard]] std::uint64_t latency_version() const { return loop_.latency_out_.version(); }
  [[nodiscard]] std::uint64_t q_version() const { return loop_.q_out_.version(); }
  /// The Q table as last published (at every trial end, stop, fault, load or replacement; rows =
  /// states) with its visit counts, always whole; returns its version (publications so far).
  std::uint64_t read_q(Eigen::MatrixXd& q, Eigen::MatrixXi& visits) const;
  /// The same without waiting: kCopied (and `version` updated) when a version newer than
  /// `version` was copied whole, kUnchanged when `version` is current (the outputs untouched),
  /// kBusy when every attempt met a publication in progress (the outputs hold nothing usable).
  rt::ReadOutcome try_read_q(Eigen::MatrixXd& q, Eigen::MatrixXi& visits,
                             std::uint64_t& version) const;
  /// When the loop last finished a period (CLOCK_MONOTONIC ns); the watchdog's heartbeat.
  [[nodiscard]] std::int64_t heartbeat_ns() const {
    return loop_.heartbeat_ns_.load(std::memory_order_acquire);
  }

  /// Polls the status every 1 ms until `done` holds; false after `timeout`, by default
  /// max(2 s, 4 periods): a command is applied at the start of the next period.
  bool wait_for(const std::function<bool(const LoopStatus&)>& done,
                std::optional<std::chrono::duration<double>> timeout = std::nullopt) const;
  /// The first status that shows the command with `ticket` applied; nothing on timeout.
  [[nodiscard]] std::optional<LoopStatus> wait_applied(
      std::uint64_t ticket,
      std::optional<std::chrono::duration<double>> timeout = std::nullopt) const;

  // --- the rings' far ends: the housekeeping thread alone ---
  [[nodiscard]] std::optional<TelemetrySample> pop_telemetry() { return telemetry_.try_pop(); }
  [[nodiscard]] std::optional<TrialSummary> pop_trial() { return trials_.try_pop(); }
  /// Frees every object the loop has retired; how many. An identification that ended goes to
  /// `identification_ended` instead, when given: its record is the point.
  std::size_t free_retired(
      const std::function<void(std::unique_ptr<IdentificationRun>)>& identification_ended = {});

  // --- fixed at construction ---
  [[nodiscard]] const LearningSpace& space() const { return loop_.space(); }
  [[nodiscard]] const ExperimentConfig& config() const { return loop_.config(); }
  /// The external agent's channel: the agent server writes its actions and reads observations.
  [[nodiscard]] AgentChannel& agent() const { return loop_.agent_channel_; }
  /// The plant, for its any-thread side (describe, health, set_calibration).
  [[nodiscard]] Plant& plant() const { return *loop_.plant_; }

 private:
  void unpack_q(std::span<const std::uint64_t> words, Eigen::MatrixXd& q,
                Eigen::MatrixXi& visits) const;

  ControlLoop& loop_;
  Mutex producers_;  ///< orders post() callers; never taken by the loop
  std::uint64_t next_ticket_ QBEAM_GUARDED_BY(producers_) = 1;
  ControlLoop::CommandRing::Producer commands_;
  ControlLoop::TelemetryRing::Consumer telemetry_;
  ControlLoop::TrialRing::Consumer trials_;
  ControlLoop::RetiredRing::Consumer retired_;
};

/// Builds a tabular controller from `policy` off the loop and hands it over.
void install_tabular(LoopHandle& loop, TabularPolicy policy);
/// Builds a network controller off the loop and hands it over.
void install_network(LoopHandle& loop, const Mlp& network);

/// Extracts the greedy policy (eq. 9) from Q, fits the network to it (Table 2, step 6) and, with
/// net.refine_generations set, refines it in simulated trials on the configured plant model
/// (learn_policy_network), and hands both to the loop; returns the network with its fit and
/// refinement. `cancelled` (the daemon closing) ends the refinement early, with the fitted
/// weights.
PolicyNetwork install_learned(LoopHandle& loop, const Eigen::MatrixXd& q,
                              const Eigen::MatrixXi& visits,
                              const std::function<bool()>& cancelled = {});
/// The same from the loop's latest Q snapshot.
PolicyNetwork install_learned(LoopHandle& loop);

}  // namespace qbeam::daemon
