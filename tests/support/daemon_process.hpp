#pragma once
// The real qbeamd as a child process: start it with arguments and environment, find the port its
// API listens on, signal it, wait for it.

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "support/build_paths.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::test {

/// Forks and execs `qbeamd args…` with stdin from /dev/null, stderr to `log_file` and `env`
/// (NAME=value) added; returns the child's pid.
inline pid_t spawn_qbeamd(const std::vector<std::string>& args,
                          const std::filesystem::path& log_file,
                          const std::vector<std::string>& env = {}) {
  const std::string& qbeamd = qbeamd_path();  // before the fork: the child only execs
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string err = log_file.string();
    if (freopen(err.c_str(), "w", stderr) == nullptr ||
        freopen("/dev/null", "r", stdin) == nullptr) {
      _exit(126);  // the test sees the exit status: no log, no daemon
    }
    for (const auto& e : env) {
      putenv(const_cast<char*>(e.c_str()));  // NOLINT: the child's own copy
    }
    std::vector<char*> argv{const_cast<char*>(qbeamd.c_str())};  // NOLINT
    for (const auto& a : args) {
      argv.push_back(const_cast<char*>(a.c_str()));  // NOLINT
    }
    argv.push_back(nullptr);
    execv(qbeamd.c_str(), argv.data());
    _exit(127);
  }
  return pid;
}

class DaemonProcess {
 public:
  DaemonProcess() = default;
  DaemonProcess(const DaemonProcess&) = delete;
  DaemonProcess& operator=(const DaemonProcess&) = delete;
  DaemonProcess(DaemonProcess&&) = delete;
  DaemonProcess& operator=(DaemonProcess&&) = delete;
  ~DaemonProcess() { kill_now(); }

  /// Starts `qbeamd args…` with stderr to `log_file`.
  void start(const std::vector<std::string>& args, const std::filesystem::path& log_file,
             const std::vector<std::string>& env = {}) {
    log_file_ = log_file;
    pid_ = spawn_qbeamd(args, log_file, env);
    reaped_ = false;  // a fixture may start the daemon again after stopping it
    exit_status_ = -1;
  }

  /// The API's port, read from the daemon's log line; nothing if it did not come up in time.
  std::optional<int> wait_for_port(std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    const std::string marker = "API and dashboard on http://";
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string log = slurp(log_file_);
      const auto at = log.find(marker);
      if (at != std::string::npos) {
        const auto colon = log.find(':', at + marker.size());
        const auto slash = log.find('/', colon);
        if (colon != std::string::npos && slash != std::string::npos) {
          return std::stoi(log.substr(colon + 1, slash - colon - 1));
        }
      }
      if (exited()) {
        return std::nullopt;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return std::nullopt;
  }

  /// Waits for exit up to `timeout`; the exit status, or -1 (after SIGKILL) on timeout.
  int wait_exit(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (exited()) {
        return exit_status_;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    kill_now();
    return -1;
  }

  int stop(std::chrono::milliseconds timeout = std::chrono::seconds(5)) {
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGTERM);
    }
    return wait_exit(timeout);
  }

  /// SIGKILL and reap: a crash, as far as the daemon can tell.
  void kill_hard() { kill_now(); }

  [[nodiscard]] std::string log() const { return slurp(log_file_); }
  [[nodiscard]] pid_t pid() const { return pid_; }

 private:
  bool exited() {
    if (reaped_) {
      return true;
    }
    int status = 0;
    if (pid_ > 0 && waitpid(pid_, &status, WNOHANG) == pid_) {
      reaped_ = true;
      exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    return reaped_;
  }

  void kill_now() {
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGKILL);
      int status = 0;
      waitpid(pid_, &status, 0);
      reaped_ = true;
      exit_status_ = -1;
    }
  }

  pid_t pid_ = -1;
  bool reaped_ = false;
  int exit_status_ = -1;
  std::filesystem::path log_file_;
};

}  // namespace qbeam::test
