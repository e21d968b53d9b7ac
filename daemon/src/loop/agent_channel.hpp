#pragma once
/// @file The external agent's way into the loop (docs/AGENTS.md): its newest action in, each
/// period's observation out, both through seqlocks, and an eventfd each way to wake the other
/// side. One writer per seqlock: the agent server's thread writes actions, the loop observations.

#include <sys/eventfd.h>
#include <unistd.h>

#include <cstdint>

#include "common/mode.hpp"
#include "rt/seqlock.hpp"

namespace qbeam::daemon {

/// How the agent's periods are clocked.
enum class AgentClock : std::uint8_t {
  kRealTime,  ///< the loop's own period (the rig, or the simulated plant at its sim speed)
  kLockStep,  ///< the simulated plant advances one period per action, as fast as the agent acts
};

/// The agent's newest action, or a reset. `sequence` counts what the agent server wrote (0 =
/// nothing yet), over every connection.
struct AgentAction {
  std::uint64_t sequence = 0;
  std::uint64_t period = 0;  ///< the observation's period it answers
  double angle_rad = 0.0;
  bool reset = false;            ///< a new episode instead of an angle
  std::uint64_t reset_seed = 0;  ///< 0: the streams go on; else the starts and the plant's noise
  double reset_start_m = -1.0;   ///< where the ball starts; < 0: at random (learn.start_*)
};

/// Why an agent's episode or its control ended, in an observation.
enum class AgentEnd : std::uint8_t {
  kRunning,
  kSettled,        ///< the paper's settle rule: held in the goal state (terminated)
  kEndStop,        ///< the ball at an end stop (terminated)
  kMaxIterations,  ///< the episode's length (truncated)
  kFallback,  ///< agent.deadline_misses periods in a row without an action: the fallback has it
  kLeft,      ///< the loop left agent mode (a mode, the e-stop, a fault)
};

/// One period as the agent sees it. `period` counts the loop's periods since the daemon started.
struct AgentObservation {
  std::uint64_t period = 0;
  std::uint64_t episode = 0;          ///< resets so far (the first episode is 1)
  std::uint64_t action_sequence = 0;  ///< of the newest action (or reset) the loop took
  double time_s = 0.0;                ///< plant time of the reading
  double position_m = 0.0;            ///< the reading
  double velocity_m_s = 0.0;          ///< the loop's estimate
  double angle_rad = 0.0;             ///< commanded in this period (in effect until the next)
  double reward = 0.0;                ///< eq. 7 of this reading (with the angle penalties, if any)
  std::int32_t iteration = 0;         ///< periods of this episode so far
  std::int32_t misses_in_row = 0;
  std::uint64_t actions = 0;  ///< actions applied, fresh or late, since the agent connected
  std::uint64_t late = 0;     ///< of those, applied a period after the one they were for
  std::uint64_t misses = 0;   ///< periods without an action to apply
  AgentEnd end = AgentEnd::kRunning;
  Mode mode = Mode::kIdle;  ///< the loop's, this period
  bool fresh = false;       ///< this period applied an action not applied before
  bool placing = false;     ///< a reset's period before the episode's first reading
};

/// An eventfd, nonblocking: signal() never blocks (a full counter is already a signal).
class EventFd {
 public:
  EventFd() : fd_(eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)) {}
  EventFd(const EventFd&) = delete;
  EventFd& operator=(const EventFd&) = delete;
  EventFd(EventFd&&) = delete;
  EventFd& operator=(EventFd&&) = delete;
  ~EventFd() {
    if (fd_ >= 0) {
      ::close(fd_);
    }
  }
  /// @note Real-time safe: one nonblocking write.
  void signal() const {
    const std::uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = ::write(fd_, &one, sizeof one);
  }
  /// Clears the counter; whether it was signalled. Nonblocking.
  bool drain() const {  // NOLINT(modernize-use-nodiscard): callers may only want it cleared
    std::uint64_t count = 0;
    return ::read(fd_, &count, sizeof count) == static_cast<ssize_t>(sizeof count);
  }
  [[nodiscard]] int fd() const { return fd_; }

 private:
  int fd_;
};

/// The channel. The loop owns it; the agent server reaches it through LoopHandle::agent().
struct AgentChannel {
  rt::Seqlock<AgentAction> action;            ///< written by the agent server alone
  rt::Seqlock<AgentObservation> observation;  ///< written by the loop alone
  EventFd action_ready;                       ///< agent server → loop (the lock-step clock)
  EventFd observation_ready;                  ///< loop → agent server
};

}  // namespace qbeam::daemon
