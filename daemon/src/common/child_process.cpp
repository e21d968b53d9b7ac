#include "common/child_process.hpp"

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>

#include "common/error.hpp"

namespace qbeam::daemon {

ChildProcess::ChildProcess(const std::vector<std::string>& args, std::size_t keep_lines,
                           LineSink sink)
    : keep_lines_(keep_lines), sink_(std::move(sink)) {
  int pipe_fds[2];
  if (pipe2(pipe_fds, O_CLOEXEC) != 0) {
    throw Error{std::string("pipe: ") + std::strerror(errno), 1};
  }
  // Everything the child needs is made before fork: after it, in a process with threads, only
  // async-signal-safe calls until exec.
  // Exec'd through /proc/self/exe (this very binary, even if replaced on disk since), named by
  // its path so that ps shows what it is.
  std::error_code ec;
  const std::string named = std::filesystem::read_symlink("/proc/self/exe", ec).string();
  std::vector<std::string> owned;
  owned.reserve(args.size() + 1);
  owned.emplace_back(ec || named.empty() ? "qbeamd" : named);
  owned.insert(owned.end(), args.begin(), args.end());
  std::vector<char*> argv;
  argv.reserve(owned.size() + 1);
  for (auto& arg : owned) {
    argv.push_back(arg.data());
  }
  argv.push_back(nullptr);
  const pid_t parent = getpid();
  pid_ = fork();
  if (pid_ < 0) {
    const int error = errno;
    ::close(pipe_fds[0]);
    ::close(pipe_fds[1]);
    pid_ = 0;
    throw Error{std::string("fork: ") + std::strerror(error), 1};
  }
  if (pid_ == 0) {
    (void)prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) {
      _exit(1);
    }
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    dup2(pipe_fds[1], STDOUT_FILENO);
    dup2(pipe_fds[1], STDERR_FILENO);
    execv("/proc/self/exe", argv.data());
    _exit(127);
  }
  ::close(pipe_fds[1]);
  output_fd_ = pipe_fds[0];
  reader_ = std::thread([this] { read_output(); });
}

void ChildProcess::read_output() {
  std::string pending;
  char buffer[4096];
  const auto take = [this](const std::string& line) {
    if (sink_) {
      sink_(line);
    }
    const MutexLock lock(mutex_);
    lines_.push_back(line);
    while (lines_.size() > keep_lines_) {
      lines_.pop_front();
    }
    changed_.notify_all();
  };
  for (;;) {
    const ssize_t n = ::read(output_fd_, buffer, sizeof buffer);
    if (n < 0 && errno == EINTR) {
      continue;
    }
    if (n <= 0) {
      break;
    }
    pending.append(buffer, static_cast<std::size_t>(n));
    std::size_t end = 0;
    while ((end = pending.find('\n')) != std::string::npos) {
      take(pending.substr(0, end));
      pending.erase(0, end + 1);
    }
  }
  if (!pending.empty()) {
    take(pending);
  }
  const MutexLock lock(mutex_);
  ended_ = true;
  changed_.notify_all();
}

std::optional<std::string> ChildProcess::wait_for_line(const std::string& needle,
                                                       std::chrono::duration<double> timeout) {
  MutexLock lock(mutex_);
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(timeout);
  for (;;) {
    for (const auto& line : lines_) {
      if (line.find(needle) != std::string::npos) {
        return line;
      }
    }
    if (ended_ || changed_.wait_until(lock.native(), deadline) == std::cv_status::timeout) {
      return std::nullopt;
    }
  }
}

void ChildProcess::reaped(int status) {
  status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  pid_ = 0;
  if (reader_.joinable()) {
    reader_.join();
  }
  ::close(output_fd_);
  output_fd_ = -1;
}

std::optional<int> ChildProcess::exited() {
  if (pid_ <= 0) {
    return status_;
  }
  int status = 0;
  const pid_t waited = waitpid(pid_, &status, WNOHANG);
  if (waited == 0) {
    return std::nullopt;
  }
  reaped(waited == pid_ ? status : -1);
  return status_;
}

int ChildProcess::stop(std::chrono::duration<double> timeout) {
  if (pid_ <= 0) {
    return status_;
  }
  (void)kill(pid_, SIGTERM);
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(timeout);
  pid_t waited = 0;
  while ((waited = waitpid(pid_, &status, WNOHANG)) == 0 &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (waited == 0) {
    (void)kill(pid_, SIGKILL);
    (void)waitpid(pid_, &status, 0);
    reaped(-1);
    status_ = -1;
    return status_;
  }
  reaped(waited == pid_ ? status : -1);
  return status_;
}

std::string ChildProcess::log() const {
  const MutexLock lock(mutex_);
  std::string text;
  for (const auto& line : lines_) {
    text += "  | " + line + "\n";
  }
  return text;
}

}  // namespace qbeam::daemon
