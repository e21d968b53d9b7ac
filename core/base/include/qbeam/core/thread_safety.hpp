#pragma once
/// @file Thread contracts the compiler checks: clang's thread-safety analysis
/// (https://clang.llvm.org/docs/ThreadSafetyAnalysis.html), on in the clang builds as an error
/// (-Wthread-safety -Werror=thread-safety, cmake/QbeamWarnings.cmake). core/ itself takes no
/// lock; the annotations, the annotated mutex and the thread roles live here so that api/ and
/// daemon/ share one set.
///
/// - A member a mutex guards says so: `int n_ QBEAM_GUARDED_BY(mutex_);`. Reading or writing it
///   without holding `mutex_` does not compile.
/// - A function that takes a lock says `QBEAM_EXCLUDES(mutex_)`; one that needs it held,
///   `QBEAM_REQUIRES(mutex_)`.
/// - A thread is a role (ThreadRole): a function only one thread may run says
///   `QBEAM_REQUIRES(rt::loop_thread)`, and that thread's entry takes the role with OnThread.
///   A call from any other thread does not compile (tests/thread_safety/).
/// With GCC the macros are empty and the types are a plain std::mutex and lock.

#include <mutex>

#if defined(__clang__)
#define QBEAM_THREAD_ATTRIBUTE(x) __attribute__((x))
#else
#define QBEAM_THREAD_ATTRIBUTE(x)
#endif

#define QBEAM_CAPABILITY(name) QBEAM_THREAD_ATTRIBUTE(capability(name))
#define QBEAM_SCOPED_CAPABILITY QBEAM_THREAD_ATTRIBUTE(scoped_lockable)
#define QBEAM_GUARDED_BY(x) QBEAM_THREAD_ATTRIBUTE(guarded_by(x))
#define QBEAM_PT_GUARDED_BY(x) QBEAM_THREAD_ATTRIBUTE(pt_guarded_by(x))
#define QBEAM_REQUIRES(...) QBEAM_THREAD_ATTRIBUTE(requires_capability(__VA_ARGS__))
#define QBEAM_ACQUIRE(...) QBEAM_THREAD_ATTRIBUTE(acquire_capability(__VA_ARGS__))
#define QBEAM_RELEASE(...) QBEAM_THREAD_ATTRIBUTE(release_capability(__VA_ARGS__))
#define QBEAM_TRY_ACQUIRE(...) QBEAM_THREAD_ATTRIBUTE(try_acquire_capability(__VA_ARGS__))
#define QBEAM_EXCLUDES(...) QBEAM_THREAD_ATTRIBUTE(locks_excluded(__VA_ARGS__))
#define QBEAM_ASSERT_CAPABILITY(x) QBEAM_THREAD_ATTRIBUTE(assert_capability(x))
#define QBEAM_RETURN_CAPABILITY(x) QBEAM_THREAD_ATTRIBUTE(lock_returned(x))
#define QBEAM_NO_THREAD_SAFETY_ANALYSIS QBEAM_THREAD_ATTRIBUTE(no_thread_safety_analysis)

namespace qbeam {

/// std::mutex as a capability the analysis knows.
class QBEAM_CAPABILITY("mutex") Mutex {
 public:
  void lock() QBEAM_ACQUIRE() { mutex_.lock(); }
  void unlock() QBEAM_RELEASE() { mutex_.unlock(); }
  bool try_lock() QBEAM_TRY_ACQUIRE(true) { return mutex_.try_lock(); }

 private:
  friend class MutexLock;
  std::mutex mutex_;
};

/// Holds a Mutex for its scope, as std::unique_lock does; native() is for a
/// std::condition_variable's wait, which gives the mutex back before it returns.
class QBEAM_SCOPED_CAPABILITY MutexLock {
 public:
  explicit MutexLock(Mutex& mutex) QBEAM_ACQUIRE(mutex) : lock_(mutex.mutex_) {}
  ~MutexLock() QBEAM_RELEASE() {}  // NOLINT(modernize-use-equals-default): = default loses it
  MutexLock(const MutexLock&) = delete;
  MutexLock& operator=(const MutexLock&) = delete;
  MutexLock(MutexLock&&) = delete;
  MutexLock& operator=(MutexLock&&) = delete;

  /// Gives the mutex back for a while, and takes it again.
  void unlock() QBEAM_RELEASE() { lock_.unlock(); }
  void lock() QBEAM_ACQUIRE() { lock_.lock(); }

  std::unique_lock<std::mutex>& native() { return lock_; }

 private:
  std::unique_lock<std::mutex> lock_;
};

/// A thread's role: held by the one thread that runs as it, from its entry (OnThread) on. It
/// costs nothing at run time; it exists for the analysis.
class QBEAM_CAPABILITY("role") ThreadRole {};

/// Takes a role for its scope: the first line of the thread that plays it.
class QBEAM_SCOPED_CAPABILITY OnThread {
 public:
  explicit OnThread([[maybe_unused]] ThreadRole& role) QBEAM_ACQUIRE(role) {}
  ~OnThread() QBEAM_RELEASE() {}  // NOLINT(modernize-use-equals-default): = default loses it
  OnThread(const OnThread&) = delete;
  OnThread& operator=(const OnThread&) = delete;
  OnThread(OnThread&&) = delete;
  OnThread& operator=(OnThread&&) = delete;
};

}  // namespace qbeam
