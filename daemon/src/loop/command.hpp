#pragma once
/// @file What other threads ask of the loop: a variant of small plain structs, queued by value.
/// The few that carry an object carry it by pointer (built off the loop, so the loop never
/// allocates); OwnedCommand is the one type that frees what a command carries, wherever it ends.

#include <Eigen/Core>
#include <cstdint>
#include <type_traits>
#include <utility>
#include <variant>

#include "common/mode.hpp"
#include "loop/agent_channel.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/policy.hpp"

namespace qbeam::daemon {
class IdentificationRun;
}  // namespace qbeam::daemon

namespace qbeam::daemon::cmd {

/// Refused (counted) for network/tabular with nothing installed, and out of safe.
struct SetMode {
  Mode mode = Mode::kIdle;
};
struct SetManualAngle {
  double angle_rad = 0.0;
};
/// A session of `trials` trials; Q is carried over. Zero fields keep the learner's values.
struct StartLearning {
  int trials = 0;
  std::uint64_t seed = 0;  ///< 0 keeps the learner's streams; otherwise they restart from it
  int max_iterations = 0;
  int settle_iterations = 0;
  /// The trials this Q learned in before the session (learn.until=gate's later rounds): the
  /// exploration schedule (temperature, ε) goes on from there, as between the paper's trials,
  /// instead of starting hot again.
  int schedule_from = 0;
};
struct StopLearning {};
/// While learning: the ball is where a person was asked to put it (manual placement), or a paused
/// placement is to be tried again. Refused otherwise.
struct ContinueTrial {};
/// Latch safe: the beam levelled in this period.
struct Estop {
  Fault reason = Fault::kEstop;  ///< kModeSafe when safe was asked for as a mode
};
/// safe → idle, when the plant's fault has cleared.
struct ResetFault {};
/// The loop takes the controller; the one it replaces comes back on the retired ring.
struct InstallTabular {
  TabularController* controller = nullptr;
};
struct InstallNetwork {
  NetworkController* controller = nullptr;
};
/// Q (and visits, when given; same shapes) copied into the table; both come back retired.
struct ReplaceQ {
  Eigen::MatrixXd* q = nullptr;
  Eigen::MatrixXi* visits = nullptr;
};
/// Q and every count to zero, and the tabular policy dropped (tabular mode → idle); refused
/// while learning.
struct ResetQ {};
/// For the PID and LQR baselines.
struct SetSetpoint {
  double setpoint_m = 0.0;
};
/// Runs the excitation at its own period until every period is recorded (mode identify), then
/// idle; the run comes back on the retired ring saying how it ended (refused: it never started).
struct StartIdentification {
  IdentificationRun* run = nullptr;
};
/// Ends a running identification (the run comes back stopped); refused otherwise.
struct StopIdentification {};
/// An agent connected (docs/AGENTS.md): mode agent, on `clock`, its episodes ended by the paper's
/// settle rule when `settle_ends`, truncated after `max_iterations` periods. After
/// `deadline_misses` periods in a row without an action, or when the agent leaves, `fallback`
/// holds the ball. Refused while learning, identifying or safe, on a plant that is not ready,
/// and for lock-step on a plant that is not the simulation.
struct StartAgent {
  AgentClock clock = AgentClock::kRealTime;
  bool settle_ends = true;
  bool end_stops_end = true;  ///< false: as the paper's trials, an episode goes on at an end stop
  int max_iterations = 0;
  int deadline_misses = 5;
  Mode fallback = Mode::kLqr;
};
/// The agent left: its fallback takes the ball (when the loop is still in agent mode).
struct StopAgent {};

}  // namespace qbeam::daemon::cmd

namespace qbeam::daemon {

using CommandBody = std::variant<cmd::SetMode, cmd::SetManualAngle, cmd::StartLearning,
                                 cmd::StopLearning, cmd::ContinueTrial, cmd::Estop, cmd::ResetFault,
                                 cmd::InstallTabular, cmd::InstallNetwork, cmd::ReplaceQ,
                                 cmd::ResetQ, cmd::SetSetpoint, cmd::StartIdentification,
                                 cmd::StopIdentification, cmd::StartAgent, cmd::StopAgent>;

/// A request into the loop (or an object retired from it), as the rings carry it.
struct Command {
  CommandBody body;
  /// Set by LoopHandle::post(): 1, 2, 3… in queue order. LoopStatus::applied_ticket says how far
  /// the loop got, so a caller waits for its own command rather than for a value that may already
  /// hold.
  std::uint64_t ticket = 0;
};
static_assert(std::is_trivially_copyable_v<Command>, "commands cross threads by value");

/// Owns what a Command carries until it is handed on (release()), and frees it otherwise: a
/// command the queue refused, one still queued when the loop ends, an object the loop retired.
/// Never used on the loop's thread, which only moves the pointers.
class OwnedCommand {
 public:
  template <class Body>
  OwnedCommand(Body body) : command_{CommandBody(std::move(body)), 0} {}  // NOLINT: implicit
  explicit OwnedCommand(const Command& taken) : command_(taken) {}
  OwnedCommand(const OwnedCommand&) = delete;
  OwnedCommand& operator=(const OwnedCommand&) = delete;
  OwnedCommand(OwnedCommand&& other) noexcept : command_(std::exchange(other.command_, {})) {}
  OwnedCommand& operator=(OwnedCommand&&) = delete;
  ~OwnedCommand();

  [[nodiscard]] const Command& get() const { return command_; }
  /// The command, whose objects the caller now owns (the loop, once queued).
  Command release() { return std::exchange(command_, {}); }

 private:
  Command command_;
};

}  // namespace qbeam::daemon
