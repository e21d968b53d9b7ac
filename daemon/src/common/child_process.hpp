#pragma once
/// @file This binary run again as a child process (`/proc/self/exe ARGS…`): its standard output
/// and error read line by line on a thread of their own, the newest lines kept (and each passed
/// to a callback), stopped with SIGTERM when it goes out of scope. The kernel sends it SIGTERM too
/// if the parent dies first (PR_SET_PDEATHSIG), so that a rig's daemon or a commissioning never
/// outlives what started it. commission runs the rig's daemon this way, and the daemon a
/// commissioning.

#include <sys/types.h>

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

class ChildProcess {
 public:
  /// Every line it writes, on the reader's thread, before it is kept.
  using LineSink = std::function<void(const std::string&)>;
  /// Starts it; throws Error when it cannot (pipe, fork). `keep_lines`: the newest kept.
  ChildProcess(const std::vector<std::string>& args, std::size_t keep_lines, LineSink sink = {});
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  ChildProcess(ChildProcess&&) = delete;
  ChildProcess& operator=(ChildProcess&&) = delete;
  ~ChildProcess() { (void)stop(); }

  [[nodiscard]] pid_t pid() const { return pid_; }
  /// Waits up to `timeout` for a line holding `needle`: that line, or nothing when the output
  /// ended or the time passed first.
  [[nodiscard]] std::optional<std::string> wait_for_line(const std::string& needle,
                                                         std::chrono::duration<double> timeout);
  /// Its exit status once it has ended (reaped here): -1 for a signal. Nothing while it runs.
  [[nodiscard]] std::optional<int> exited();
  /// SIGTERM, then up to `timeout` for it to end (SIGKILL after); its exit status, -1 when it
  /// was killed or ended on a signal. Safe to call again.
  int stop(std::chrono::duration<double> timeout = std::chrono::seconds(20));
  /// The newest lines, each "  | line\n".
  [[nodiscard]] std::string log() const;

 private:
  void read_output();
  void reaped(int status);

  pid_t pid_ = 0;
  int status_ = -1;
  int output_fd_ = -1;
  std::size_t keep_lines_;
  LineSink sink_;
  std::thread reader_;
  mutable Mutex mutex_;
  std::condition_variable changed_;
  bool ended_ QBEAM_GUARDED_BY(mutex_) = false;
  std::deque<std::string> lines_ QBEAM_GUARDED_BY(mutex_);
};

}  // namespace qbeam::daemon
