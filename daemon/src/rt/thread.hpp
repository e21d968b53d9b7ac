#pragma once
/// @file Starting the real-time thread and preparing the process for it: a SCHED_FIFO thread with
/// a prefaulted stack and a name, memory locked, small stacks for every later thread.

#include <pthread.h>

#include <cstddef>
#include <functional>
#include <string>

namespace qbeam::rt {

/// What a FifoThread touches of its stack before its body runs.
inline constexpr std::size_t kPrefaultBytes = std::size_t{256} * 1024;

struct FifoThreadOptions {
  std::string name;  ///< at most 15 characters (the kernel's limit), shown by ps and top
  std::string role = "real-time";  ///< what log lines call it: "the <role> thread"
  int priority = 80;               ///< SCHED_FIFO 1..99; 0: SCHED_OTHER, as asked (no warning)
  int cpu = -1;                    ///< pinned to this CPU; -1 = any
  std::size_t stack_bytes = std::size_t{1024} * 1024;  ///< at least 2 × kPrefaultBytes
};

/// A started thread: SCHED_FIFO, or SCHED_OTHER (with `warning` saying why) without the
/// privilege for it or (priority 0) when not asked for it; its stack prefaulted either way.
class FifoThread {
 public:
  /// Starts `body` on a new thread. Throws std::runtime_error when no thread can be made.
  FifoThread(const FifoThreadOptions& options, std::function<void()> body);
  FifoThread(const FifoThread&) = delete;
  FifoThread& operator=(const FifoThread&) = delete;
  FifoThread(FifoThread&&) = delete;
  FifoThread& operator=(FifoThread&&) = delete;
  /// Joins, unless join() did.
  ~FifoThread();

  void join();
  [[nodiscard]] bool realtime() const { return realtime_; }
  [[nodiscard]] const std::string& warning() const { return warning_; }

 private:
  static void* main(void* self);

  std::function<void()> body_;
  std::string name_;
  pthread_t thread_{};
  bool joinable_ = false;
  bool realtime_ = false;
  std::string warning_;
};

/// Takes `cpu` out of the calling thread's CPUs, so that it and every thread it starts from now
/// on run elsewhere: the real-time thread pinned to `cpu` then shares it with no thread of the
/// process (their wake-ups would send it rescheduling interrupts). Empty on success or when `cpu`
/// is -1; else why not (`cpu` is the only CPU the process may use, or the call failed).
std::string keep_off_cpu(int cpu);

/// mlockall: what is mapped now populated and locked, later mappings locked as they are touched
/// (MCL_ONFAULT). Empty on success, else the error.
std::string lock_memory();

/// The stack size of every thread created from now on without attributes of its own (the API's
/// pool): with memory locked, glibc's default 8 MiB would be locked for each.
void set_default_stack_size(std::size_t bytes);

/// What a sanitizer's thread-local state takes from each thread's stack (ThreadSanitizer's is
/// 786 KiB of static TLS), to be added to every stack size asked for.
#if defined(QBEAM_TSAN)
inline constexpr std::size_t kStackTlsReserve = std::size_t{1024} * 1024;
#else
inline constexpr std::size_t kStackTlsReserve = 0;
#endif

}  // namespace qbeam::rt
