#pragma once
// Counts every heap allocation and free of the test binary that includes this header (in exactly
// one of its files: it replaces the global operator new and delete).

#include <atomic>
#include <cstdlib>
#include <new>

// The replacements pair malloc with free on purpose; GCC sees operator new/delete and warns.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace qbeam::test {
inline std::atomic<long> g_allocations{0};
inline std::atomic<long> g_frees{0};
inline std::atomic<bool> g_counting{false};

/// Counts from construction to destruction.
class CountAllocations {
 public:
  CountAllocations() {
    g_allocations = 0;
    g_frees = 0;
    g_counting = true;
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
  if (qbeam::test::g_counting.load(std::memory_order_relaxed)) {
    qbeam::test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  }
  if (void* p = std::malloc(size == 0 ? 1 : size)) {
    return p;
  }
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
  if (p != nullptr && qbeam::test::g_counting.load(std::memory_order_relaxed)) {
    qbeam::test::g_frees.fetch_add(1, std::memory_order_relaxed);
  }
  std::free(p);
}
void operator delete(void* p, std::size_t /*size*/) noexcept { operator delete(p); }
