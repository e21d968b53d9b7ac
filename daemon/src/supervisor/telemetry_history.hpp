#pragma once
/// @file The telemetry the API serves: the newest samples the housekeeping thread drained from
/// the loop, and waits for newer ones (the SSE stream).

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <optional>
#include <span>
#include <vector>

#include "loop/control_loop.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

class TelemetryHistory {
 public:
  /// The housekeeping thread: appends, keeping the newest `capacity` samples; wakes waiters.
  void append(std::span<const TelemetrySample> samples, std::size_t capacity);
  /// Samples after sequence `after` (the newest `limit` when absent), up to `limit`; waits up to
  /// `wait` for one when there is none yet.
  [[nodiscard]] std::vector<TelemetrySample> after(std::optional<std::uint64_t> after,
                                                   std::size_t limit,
                                                   std::chrono::milliseconds wait);
  [[nodiscard]] std::uint64_t newest_sequence() const;
  /// Ends every wait, now and from then on (shutdown).
  void close();

 private:
  mutable Mutex mutex_;
  std::condition_variable cv_;
  std::deque<TelemetrySample> samples_ QBEAM_GUARDED_BY(mutex_);
  std::uint64_t newest_ QBEAM_GUARDED_BY(mutex_) = 0;
  bool closed_ QBEAM_GUARDED_BY(mutex_) = false;
};

}  // namespace qbeam::daemon
