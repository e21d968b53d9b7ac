#pragma once
// Counts every heap allocation and free of the test binary that includes this header (in exactly
// one of its files: it replaces the global operator new and delete).

#include <pthread.h>

#include <atomic>
#include <cstdlib>
#include <new>

// The replacements pair malloc with free on purpose; GCC sees operator new/delete and warns.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace qbeam::test {
inline std::atomic<long> g_allocations{0};
inline std::atomic<long> g_frees{0};
inline std::atomic<bool> g_counting{false};
inline std::atomic<bool> g_this_thread_only{false};
inline std::atomic<pthread_t> g_thread{};  // the counted thread when g_this_thread_only

inline bool counted() {
  return g_counting.load(std::memory_order_acquire) &&
         (!g_this_thread_only.load(std::memory_order_relaxed) ||
          pthread_equal(pthread_self(), g_thread.load(std::memory_order_relaxed)) != 0);
}

/// Counts from construction to destruction: every thread's allocations, or (`this_thread_only`)
/// those of the constructing thread — the loop's, when other threads of the test (a fake device,
/// a link thread) allocate by design.
class CountAllocations {
 public:
  explicit CountAllocations(bool this_thread_only = false) {
    g_allocations = 0;
    g_frees = 0;
    g_thread = pthread_self();
    g_this_thread_only = this_thread_only;
    g_counting.store(true, std::memory_order_release);
  }
  CountAllocations(const CountAllocations&) = delete;
  CountAllocations& operator=(const CountAllocations&) = delete;
  CountAllocations(CountAllocations&&) = delete;
  CountAllocations& operator=(CountAllocations&&) = delete;
  ~CountAllocations() { g_counting = false; }
  static long allocations() { return g_allocations.load(); }
  static long frees() { return g_frees.load(); }
};
}  // namespace qbeam::test

void* operator new(std::size_t size) {
  if (qbeam::test::counted()) {
    qbeam::test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  }
  if (void* p = std::malloc(size == 0 ? 1 : size)) {
    return p;
  }
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
  if (p != nullptr && qbeam::test::counted()) {
    qbeam::test::g_frees.fetch_add(1, std::memory_order_relaxed);
  }
  std::free(p);
}
void operator delete(void* p, std::size_t /*size*/) noexcept { operator delete(p); }
