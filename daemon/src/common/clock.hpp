#pragma once
/// @file The daemon's clocks: CLOCK_MONOTONIC for every interval (the loop's deadlines, ages,
/// timeouts), UTC for what people read (session start times). monotonic_ns() is real-time safe.

#include <cstdint>
#include <ctime>
#include <string>

namespace qbeam::daemon {

/// CLOCK_MONOTONIC in ns. @note Real-time safe (a vDSO call).
inline std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

/// Seconds since `start_ns` of monotonic_ns(). @note Real-time safe.
inline double seconds_since(std::int64_t start_ns) {
  return static_cast<double>(monotonic_ns() - start_ns) * 1e-9;
}

/// ns → timespec, for clock_nanosleep. @note Real-time safe.
inline timespec to_timespec(std::int64_t ns) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(ns % 1'000'000'000);
  return ts;
}

/// Now, UTC, ISO 8601 to the second. Not real-time (it allocates).
std::string utc_timestamp();

}  // namespace qbeam::daemon
