#include "supervisor/telemetry_history.hpp"

#include <algorithm>

namespace qbeam::daemon {

void TelemetryHistory::append(std::span<const TelemetrySample> samples, std::size_t capacity) {
  if (samples.empty()) {
    return;
  }
  {
    const MutexLock lock(mutex_);
    for (const auto& sample : samples) {
      samples_.push_back(sample);
      newest_ = sample.sequence;
    }
    while (samples_.size() > capacity) {
      samples_.pop_front();
    }
  }
  cv_.notify_all();
}

std::vector<TelemetrySample> TelemetryHistory::after(std::optional<std::uint64_t> after,
                                                     std::size_t limit,
                                                     std::chrono::milliseconds wait) {
  MutexLock lock(mutex_);
  if (after && wait.count() > 0) {
    cv_.wait_for(lock.native(), wait, [&]() QBEAM_REQUIRES(mutex_) {
      return closed_ || (!samples_.empty() && newest_ > *after);
    });
  }
  auto first = samples_.begin();
  if (after) {
    first = std::upper_bound(
        samples_.begin(), samples_.end(), *after,
        [](std::uint64_t seq, const TelemetrySample& s) { return seq < s.sequence; });
  } else if (samples_.size() > limit) {
    first = samples_.end() - static_cast<std::ptrdiff_t>(limit);
  }
  std::vector<TelemetrySample> picked;
  for (auto it = first; it != samples_.end() && picked.size() < limit; ++it) {
    picked.push_back(*it);
  }
  return picked;
}

std::uint64_t TelemetryHistory::newest_sequence() const {
  const MutexLock lock(mutex_);
  return newest_;
}

void TelemetryHistory::close() {
  {
    const MutexLock lock(mutex_);
    closed_ = true;
  }
  cv_.notify_all();
}

}  // namespace qbeam::daemon
