#pragma once
/// @file Fixed histogram of durations in 1 µs buckets, as cyclictest keeps them.

#include <array>
#include <cstdint>

namespace qbeam::rt {

/// Counts durations in 1 µs buckets up to Buckets µs, with an overflow count, min, max and sum.
/// Single writer; copy it (it is plain) for readers through a Seqlock or after the writer stops.
/// @note record() is real-time safe.
template <std::size_t Buckets>
struct LatencyHistogram {
  std::array<std::uint32_t, Buckets> counts{};
  std::uint64_t overflow = 0;  ///< samples of Buckets µs or more
  std::uint64_t samples = 0;
  std::int64_t min_ns = INT64_MAX;
  std::int64_t max_ns = 0;
  std::int64_t sum_ns = 0;

  void record(std::int64_t ns) {
    if (ns < 0) {
      ns = 0;
    }
    const auto bucket = static_cast<std::uint64_t>(ns / 1000);
    if (bucket < Buckets) {
      ++counts[bucket];
    } else {
      ++overflow;
    }
    ++samples;
    min_ns = ns < min_ns ? ns : min_ns;
    max_ns = ns > max_ns ? ns : max_ns;
    sum_ns += ns;
  }

  /// The upper edge, in µs, of the bucket holding quantile q (0..1); Buckets when it lies in the
  /// overflow, 0 with no samples. The same rule as cyclictest's histogram percentiles.
  [[nodiscard]] double quantile_us(double q) const {
    if (samples == 0) {
      return 0.0;
    }
    const auto rank = static_cast<std::uint64_t>(q * static_cast<double>(samples - 1)) + 1;
    std::uint64_t seen = 0;
    for (std::size_t b = 0; b < Buckets; ++b) {
      seen += counts[b];
      if (seen >= rank) {
        return static_cast<double>(b + 1);
      }
    }
    return static_cast<double>(Buckets);
  }

  [[nodiscard]] double mean_us() const {
    return samples == 0 ? 0.0 : static_cast<double>(sum_ns) / static_cast<double>(samples) / 1e3;
  }
};

}  // namespace qbeam::rt
