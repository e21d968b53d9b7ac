#pragma once
/// @file Deterministic random numbers: the same sequence for a seed on every platform.

#include <array>
#include <cstdint>

namespace qbeam {

/// xoshiro256** seeded through splitmix64. Unlike the standard distributions, every derived
/// number (uniform, normal) is computed here, so a seed gives identical results with any library.
/// @note All methods are real-time safe (no allocation, no system call).
class Rng {
 public:
  explicit Rng(std::uint64_t seed);

  std::uint64_t next_u64();
  /// Uniform in [0, 1) with 53 random bits.
  double uniform01();
  /// Uniform in [lo, hi).
  double uniform(double lo, double hi);
  /// Uniform integer in [0, n); n must be positive.
  int uniform_int(int n);
  /// Standard normal deviate (Marsaglia's polar method).
  double normal();

 private:
  std::array<std::uint64_t, 4> state_{};
  double spare_normal_ = 0.0;
  bool has_spare_normal_ = false;
};

/// Derives an independent seed for a sub-stream (e.g. sensor noise vs. exploration) from one
/// experiment seed, so adding a consumer does not shift the others' sequences.
std::uint64_t derive_seed(std::uint64_t seed, std::uint64_t stream);

/// derive_seed, as a run.seed: from 1 to 2^53 − 1, a JSON number a browser reads exactly (a
/// daemon's later sessions, learn.until=gate's fresh Q tables).
std::uint64_t derive_run_seed(std::uint64_t seed, std::uint64_t stream);

}  // namespace qbeam
