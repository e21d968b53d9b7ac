#pragma once
// What cyclictest does, inside a test: one thread per CPU, pinned, at SCHED_FIFO 80 (the loop's
// priority) when allowed, waking every millisecond to absolute deadlines and keeping how late it
// woke. The loop under test counts an overrun only when it woke about a whole period late; when
// these threads woke that late too, on a CPU of the machine, the machine stalled (a virtual CPU
// descheduled by its host stalls every thread on it), not the loop. Tests that require the loop
// to keep its period judge its overruns against what this saw.

#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <ctime>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

namespace qbeam::test {

class StallWatch {
 public:
  /// Counts wake-ups later than `stall_s` (pass about the loop's period).
  explicit StallWatch(double stall_s)
      : stall_ns_(static_cast<std::int64_t>(stall_s * 1e9)),
        cpus_(static_cast<int>(std::max(1L, sysconf(_SC_NPROCESSORS_ONLN)))) {
    threads_.reserve(static_cast<std::size_t>(cpus_));
    for (int cpu = 0; cpu < cpus_; ++cpu) {
      threads_.emplace_back([this, cpu] { watch(cpu); });
    }
  }
  StallWatch(const StallWatch&) = delete;
  StallWatch& operator=(const StallWatch&) = delete;
  StallWatch(StallWatch&&) = delete;
  StallWatch& operator=(StallWatch&&) = delete;
  ~StallWatch() {
    stop_ = true;
    for (auto& t : threads_) {
      t.join();
    }
  }

  /// Wake-ups, on any CPU, later than the stall threshold so far.
  [[nodiscard]] long stalls() const { return stalls_.load(); }
  [[nodiscard]] double worst_ms() const { return static_cast<double>(worst_ns_.load()) / 1e6; }
  [[nodiscard]] std::string summary() const {
    return "the machine (a 1 ms SCHED_FIFO thread on each of " + std::to_string(cpus_) +
           " CPUs) woke at worst " + std::to_string(worst_ms()) + " ms late, " +
           std::to_string(stalls()) + " times later than " +
           std::to_string(static_cast<double>(stall_ns_) / 1e6) + " ms";
  }

 private:
  static std::int64_t now_ns() {
    timespec ts{};
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
  }

  void watch(int cpu) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<std::size_t>(cpu), &set);
    pthread_setaffinity_np(pthread_self(), sizeof set, &set);
    sched_param sp{};
    sp.sched_priority = 80;
    pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);  // stays SCHED_OTHER without privilege
    constexpr std::int64_t kPeriod_ns = 1'000'000;
    std::int64_t deadline = now_ns();
    while (!stop_.load()) {
      deadline += kPeriod_ns;
      const timespec at{static_cast<time_t>(deadline / 1'000'000'000),
                        static_cast<long>(deadline % 1'000'000'000)};
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &at, nullptr) != 0) {
      }
      const std::int64_t late = now_ns() - deadline;
      std::int64_t worst = worst_ns_.load();
      while (late > worst && !worst_ns_.compare_exchange_weak(worst, late)) {
      }
      if (late > stall_ns_) {
        ++stalls_;
        deadline = now_ns();  // as the loop does: no burst of catch-up wake-ups
      }
    }
  }

  const std::int64_t stall_ns_;
  const int cpus_;
  std::atomic<bool> stop_{false};
  std::atomic<long> stalls_{0};
  std::atomic<std::int64_t> worst_ns_{0};
  std::vector<std::thread> threads_;
};

/// The loop's overruns over a test, judged against the machine: at most `allowed`, plus one for
/// each time the machine itself stalled a whole loop period (the loop skips the periods a stall
/// cost it, so one stall is one overrun).
inline void expect_overruns_at_most(long overruns, long allowed, const StallWatch& machine) {
  std::cout << "[          ] loop overruns " << overruns << "; " << machine.summary() << "\n";
  EXPECT_LE(overruns, allowed + machine.stalls()) << machine.summary();
}

}  // namespace qbeam::test
