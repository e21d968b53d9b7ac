#pragma once
// What cyclictest does, inside a test: one thread per CPU, pinned, at SCHED_FIFO 80 (the loop's
// priority) when allowed, waking every millisecond to absolute deadlines and keeping how late it
// woke. The loop under test counts an overrun when a period's work ended a whole period after its
// deadline. When a CPU of the machine lost that much time within about one period — one wake-up
// that late, or several shorter stalls close together (a virtual CPU descheduled by its host
// twice in 20 ms) — the machine stalled, not the loop: a thread of the same priority on that CPU
// lost the time too. A loop that waits in the kernel on its own (for a worker of lower priority,
// say) does not make these threads late, and is not excused. Tests that require the loop to keep
// its period judge its overruns against what this saw.

#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <ctime>
#include <deque>
#include <iostream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace qbeam::test {

/// The time a CPU lost over the last `window_ns`, from the spans between missed deadlines and
/// late wake-ups. A span that began before the window counts for the part inside it, so one
/// wake-up later than the whole window fills it (a span must not be dropped for where it began).
class LostTimeWindow {
 public:
  explicit LostTimeWindow(std::int64_t window_ns) : window_ns_(window_ns) {}

  /// The CPU lost [since, until); spans arrive in order and do not overlap.
  void add(std::int64_t since, std::int64_t until) {
    if (until > since) {
      spans_.emplace_back(since, until);
    }
  }
  /// The lost time within (now - window, now].
  [[nodiscard]] std::int64_t lost_ns(std::int64_t now) {
    const std::int64_t from = now - window_ns_;
    while (!spans_.empty() && spans_.front().second <= from) {
      spans_.pop_front();
    }
    std::int64_t lost = 0;
    for (const auto& [since, until] : spans_) {
      lost += std::min(until, now) - std::max(since, from);
    }
    return lost;
  }
  void clear() { spans_.clear(); }

 private:
  std::int64_t window_ns_;
  std::deque<std::pair<std::int64_t, std::int64_t>> spans_;  // [since, until)
};

class StallWatch {
 public:
  /// Counts the times a CPU lost more than `stall_s` (pass about the loop's period) within one
  /// window of `stall_s` + 1 ms. A thread waking every millisecond sees a stall up to 1 ms short
  /// (one that starts just after it woke), so the window's loss is held to `stall_s` less 2 ms:
  /// one short count at either end.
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

  /// Windows, on any CPU, that lost more than the stall threshold so far.
  [[nodiscard]] long stalls() const { return stalls_.load(); }
  /// The latest wake-up, ms.
  [[nodiscard]] double worst_ms() const { return static_cast<double>(worst_ns_.load()) / 1e6; }
  /// The most time one CPU lost within one window, or at once (a wake-up later than the window),
  /// ms: a bound on what the machine took from a period's work.
  [[nodiscard]] double worst_lost_ms() const {
    return static_cast<double>(worst_lost_ns_.load()) / 1e6;
  }
  [[nodiscard]] std::string summary() const {
    return "the machine (a 1 ms SCHED_FIFO thread on each of " + std::to_string(cpus_) +
           " CPUs) woke at worst " + std::to_string(worst_ms()) + " ms late and lost at worst " +
           std::to_string(worst_lost_ms()) + " ms within " +
           std::to_string(static_cast<double>(window_ns_) / 1e6) + " ms, " +
           std::to_string(stalls()) + " times more than " +
           std::to_string(static_cast<double>(stall_ns_ - 2 * kPeriod_ns) / 1e6) + " ms";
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
    std::int64_t deadline = now_ns();
    std::int64_t lost_until = deadline;  // the time lost so far is counted up to here
    LostTimeWindow lost(window_ns_);
    while (!stop_.load()) {
      deadline += kPeriod_ns;
      const timespec at{static_cast<time_t>(deadline / 1'000'000'000),
                        static_cast<long>(deadline % 1'000'000'000)};
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &at, nullptr) != 0) {
      }
      const std::int64_t woke = now_ns();
      const std::int64_t late = woke - deadline;
      raise(worst_ns_, late);
      // The time from the deadline to the wake-up was lost, less what an earlier late wake-up
      // already counted (the deadlines a stall passed all wake at once after it).
      const std::int64_t since = std::max(deadline, lost_until);
      if (woke > since) {
        lost.add(since, woke);
        lost_until = woke;
      }
      const std::int64_t lost_in_window = lost.lost_ns(woke);
      raise(worst_lost_ns_, std::max(lost_in_window, late));
      if (lost_in_window > stall_ns_ - 2 * kPeriod_ns) {
        ++stalls_;
        lost.clear();
      }
      if (late > stall_ns_) {
        deadline = woke;  // as the loop does: no burst of catch-up wake-ups
      }
    }
  }

  static void raise(std::atomic<std::int64_t>& worst, std::int64_t value) {
    std::int64_t seen = worst.load();
    while (value > seen && !worst.compare_exchange_weak(seen, value)) {
    }
  }

  static constexpr std::int64_t kPeriod_ns = 1'000'000;
  const std::int64_t stall_ns_;
  const std::int64_t window_ns_ = stall_ns_ + kPeriod_ns;
  const int cpus_;
  std::atomic<bool> stop_{false};
  std::atomic<long> stalls_{0};
  std::atomic<std::int64_t> worst_ns_{0};
  std::atomic<std::int64_t> worst_lost_ns_{0};
  std::vector<std::thread> threads_;
};

/// The loop's overruns over a test, judged against the machine: at most `allowed`, plus one for
/// each time the machine itself took a whole loop period (the loop skips the periods a stall
/// cost it, so one stall is one overrun).
inline void expect_overruns_at_most(long overruns, long allowed, const StallWatch& machine) {
  std::cout << "[          ] loop overruns " << overruns << "; " << machine.summary() << "\n";
  EXPECT_LE(overruns, allowed + machine.stalls()) << machine.summary();
}

}  // namespace qbeam::test
