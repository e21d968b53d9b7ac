#pragma once
/// @file The agent socket (docs/AGENTS.md): a Unix SOCK_SEQPACKET socket on which one external
/// agent at a time drives mode agent. Its own thread, off the loop: frames in, the loop's
/// channel (loop/agent_channel.hpp) and commands through the LoopHandle, observations out.

#include <atomic>
#include <cstdint>
#include <span>
#include <string>
#include <thread>

#include "loop/agent_channel.hpp"
#include "loop/loop_handle.hpp"
#include "plant/plant.hpp"

namespace qbeam::daemon {

class AgentServer {
 public:
  struct Settings {
    std::string path;   ///< the socket's
    std::string token;  ///< the API's bearer token; empty = none asked
    int deadline_misses = 5;
    Mode fallback = Mode::kLqr;
  };

  /// Binds and listens (a stale socket at `path` is replaced; anything else there is not);
  /// std::runtime_error naming the path and why it cannot. The thread starts here.
  AgentServer(LoopHandle& loop, Settings settings);
  AgentServer(const AgentServer&) = delete;
  AgentServer& operator=(const AgentServer&) = delete;
  AgentServer(AgentServer&&) = delete;
  AgentServer& operator=(AgentServer&&) = delete;
  /// Ends the connection (the fallback takes the ball), the thread, and removes the socket.
  ~AgentServer();

  [[nodiscard]] const std::string& path() const { return settings_.path; }

 private:
  void run();
  void serve(int fd);
  /// One frame of the agent's; false when the connection is to end.
  bool on_frame(int fd, std::span<const unsigned char> frame);
  bool on_hello(int fd, std::span<const unsigned char> frame);
  /// Writes an action (or reset) for the loop and wakes it; its sequence.
  std::uint64_t write_action(AgentAction action);
  /// Lock-step: the observation answering `sequence` (a reset's: its episode's first reading),
  /// sent; false after 5 s without one (an error frame is sent instead).
  bool reply_lockstep(int fd, std::uint64_t sequence, bool reset);
  /// Real time: every observation not sent yet, as the loop publishes them.
  void stream(int fd);
  void send_observation(int fd, const AgentObservation& obs);
  void leave();

  LoopHandle& loop_;
  AgentChannel& channel_;
  Settings settings_;
  int listen_fd_ = -1;
  EventFd stop_;
  std::thread thread_;
  // The connection's, on the server's thread alone.
  bool hello_ = false;
  AgentClock clock_ = AgentClock::kRealTime;
  std::uint64_t sequence_ = 0;
  std::uint64_t sent_period_ = 0;
  bool sent_any_ = false;
  bool episode_running_ = false;  ///< lock-step: the newest reply was of a running episode
  AgentObservation last_{};
};

}  // namespace qbeam::daemon
