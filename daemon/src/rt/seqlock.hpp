#pragma once
/// @file A single-writer snapshot that readers copy without ever blocking the writer.

#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <optional>
#include <thread>
#include <type_traits>

namespace qbeam::rt {

/// Sequence lock over a plain value. The one writer (the real-time loop) never waits; readers
/// retry while a write is in progress. The value is stored as atomic words (release stores,
/// acquire loads: plain moves on x86) so that a torn read is detected by the sequence number
/// rather than being a data race.
/// @note write() is real-time safe.
template <class T>
class Seqlock {
  static_assert(std::is_trivially_copyable_v<T>, "seqlock values are plain values");
  static constexpr std::size_t kWords =
      (sizeof(T) + sizeof(std::uint64_t) - 1) / sizeof(std::uint64_t);

 public:
  Seqlock() { write(T{}); }

  /// Writer side: publish a new value.
  void write(const T& value) {
    std::array<std::uint64_t, kWords> words{};
    std::memcpy(words.data(), &value, sizeof(T));
    const std::uint64_t seq = sequence_.load(std::memory_order_relaxed);
    sequence_.store(seq + 1, std::memory_order_relaxed);  // odd: write in progress
    // Release on each word keeps the odd sequence ahead of it (no standalone fences, which
    // ThreadSanitizer does not model).
    for (std::size_t i = 0; i < kWords; ++i) {
      data_[i].store(words[i], std::memory_order_release);
    }
    sequence_.store(seq + 2, std::memory_order_release);
  }

  /// Reader side: a consistent copy, or nothing after `max_attempts` torn reads.
  [[nodiscard]] std::optional<T> try_read(int max_attempts = 1000) const {
    std::array<std::uint64_t, kWords> words{};
    for (int attempt = 0; attempt < max_attempts; ++attempt) {
      const std::uint64_t before = sequence_.load(std::memory_order_acquire);
      if ((before & 1U) != 0U) {
        continue;
      }
      // Acquire on each word keeps the re-check of the sequence behind it.
      for (std::size_t i = 0; i < kWords; ++i) {
        words[i] = data_[i].load(std::memory_order_acquire);
      }
      if (sequence_.load(std::memory_order_relaxed) == before) {
        T value;
        std::memcpy(static_cast<void*>(&value), words.data(), sizeof(T));
        return value;
      }
    }
    return std::nullopt;
  }

  /// Reader side for threads that may wait (never the real-time one): a consistent copy, always.
  /// A write holds the sequence odd only while it copies, so this yields until that copy ends.
  /// try_read() alone can give up while the writer is mid-copy (a slow reader, a preempted one,
  /// ThreadSanitizer's slowed stores), and a caller that then falls back to a default value
  /// reports something the writer never wrote.
  [[nodiscard]] T read() const {
    for (;;) {
      if (auto value = try_read()) {
        return *value;
      }
      std::this_thread::yield();
    }
  }

  /// Writes so far (the sequence number halved).
  [[nodiscard]] std::uint64_t version() const {
    return sequence_.load(std::memory_order_acquire) / 2;
  }

 private:
  std::atomic<std::uint64_t> sequence_{0};
  std::array<std::atomic<std::uint64_t>, kWords> data_{};
};

}  // namespace qbeam::rt
