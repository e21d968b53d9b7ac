#pragma once
/// @file Single-writer snapshots that readers copy without ever blocking the writer: a plain value
/// (Seqlock<T>) or an array of words sized at run time (SeqlockArray, the loop's Q table).

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <optional>
#include <span>
#include <thread>
#include <type_traits>
#include <vector>

namespace qbeam::rt {

/// What a reader's try_read() found.
enum class ReadOutcome : std::uint8_t {
  kCopied,     ///< a whole, consistent copy of a newer version is in the output
  kUnchanged,  ///< the version is the one the caller already holds; the output is untouched
  kBusy,       ///< every attempt met a write in progress; the output holds nothing usable
};

/// The sequence protocol both snapshot types share. Words are atomics (release stores, acquire
/// loads: plain moves on x86) so that a torn read is detected by the sequence number rather than
/// being a data race; release on each word keeps the odd sequence ahead of it, acquire on each
/// word keeps the re-check behind it (no standalone fences, which ThreadSanitizer does not model).
class SeqlockWords {
 public:
  /// Writer side: publishes words[i] = word_at(i) for every i. @note Real-time safe.
  template <class WordAt>
  static void write(std::atomic<std::uint64_t>& sequence,
                    std::span<std::atomic<std::uint64_t>> words, const WordAt& word_at) {
    const std::uint64_t seq = sequence.load(std::memory_order_relaxed);
    sequence.store(seq + 1, std::memory_order_relaxed);  // odd: write in progress
    for (std::size_t i = 0; i < words.size(); ++i) {
      words[i].store(word_at(i), std::memory_order_release);
    }
    sequence.store(seq + 2, std::memory_order_release);
  }

  /// Reader side: copies `words` into `out` (same size) unless the writer's version is `version`
  /// already; on kCopied `version` becomes the copy's. Never returns a torn copy as kCopied.
  static ReadOutcome try_read(const std::atomic<std::uint64_t>& sequence,
                              std::span<const std::atomic<std::uint64_t>> words,
                              std::span<std::uint64_t> out, std::uint64_t& version,
                              int max_attempts) {
    for (int attempt = 0; attempt < max_attempts; ++attempt) {
      const std::uint64_t before = sequence.load(std::memory_order_acquire);
      if ((before & 1U) != 0U) {
        continue;
      }
      if (before / 2 == version) {
        return ReadOutcome::kUnchanged;
      }
      for (std::size_t i = 0; i < words.size(); ++i) {
        out[i] = words[i].load(std::memory_order_acquire);
      }
      if (sequence.load(std::memory_order_relaxed) == before) {
        version = before / 2;
        return ReadOutcome::kCopied;
      }
    }
    return ReadOutcome::kBusy;
  }
};

/// An array of 64-bit words, sized at construction, with one writer (the real-time loop) that
/// never waits and readers that never see a torn copy.
class SeqlockArray {
 public:
  explicit SeqlockArray(std::size_t words) : words_(words) {}

  [[nodiscard]] std::size_t size() const { return words_.size(); }

  /// Writer side. @note Real-time safe: no allocation, no wait.
  template <class WordAt>
  void write(const WordAt& word_at) {
    SeqlockWords::write(sequence_, words_, word_at);
  }

  /// Reader side, for any thread: kCopied with a whole copy newer than `version` (which it
  /// updates), kUnchanged when `version` is current, kBusy after `max_attempts` torn reads.
  /// `out` must hold size() words.
  ReadOutcome try_read(std::span<std::uint64_t> out, std::uint64_t& version,
                       int max_attempts = 1000) const {
    return SeqlockWords::try_read(sequence_, words_, out, version, max_attempts);
  }

  /// Reader side for threads that may wait (never the real-time one): a whole copy, always; its
  /// version. A write holds the sequence odd only while it copies, so this yields until one
  /// attempt falls between two writes.
  std::uint64_t read(std::span<std::uint64_t> out) const {  // NOLINT(modernize-use-nodiscard)
    for (;;) {
      std::uint64_t version = kNoVersion;
      if (try_read(out, version) == ReadOutcome::kCopied) {
        return version;
      }
      std::this_thread::yield();
    }
  }

  /// Writes so far.
  [[nodiscard]] std::uint64_t version() const {
    return sequence_.load(std::memory_order_acquire) / 2;
  }

  /// A version no write ever has: try_read() with it always copies.
  static constexpr std::uint64_t kNoVersion = UINT64_MAX;

 private:
  std::atomic<std::uint64_t> sequence_{0};
  std::vector<std::atomic<std::uint64_t>> words_;
};

/// Sequence lock over a plain value, on the same protocol as SeqlockArray.
/// @note write() is real-time safe.
template <class T>
class Seqlock {
  static_assert(std::is_trivially_copyable_v<T>, "seqlock values are plain values");
  static constexpr std::size_t kWords =
      (sizeof(T) + sizeof(std::uint64_t) - 1) / sizeof(std::uint64_t);

 public:
  Seqlock() { write(T{}); }

  /// Writer side: publish a new value, word by word straight from it (no copy of T on the
  /// writer's stack: the loop's latency histograms are 8 KB).
  void write(const T& value) {
    const auto* bytes = static_cast<const unsigned char*>(static_cast<const void*>(&value));
    SeqlockWords::write(sequence_, data_, [bytes](std::size_t i) {
      std::uint64_t word = 0;
      const std::size_t at = i * sizeof word;
      std::memcpy(&word, bytes + at, std::min(sizeof word, sizeof(T) - at));
      return word;
    });
  }

  /// Reader side: a consistent copy, or nothing after `max_attempts` torn reads.
  [[nodiscard]] std::optional<T> try_read(int max_attempts = 1000) const {
    std::array<std::uint64_t, kWords> words{};
    std::uint64_t version = SeqlockArray::kNoVersion;
    if (SeqlockWords::try_read(sequence_, data_, words, version, max_attempts) !=
        ReadOutcome::kCopied) {
      return std::nullopt;
    }
    T value;
    std::memcpy(static_cast<void*>(&value), words.data(), sizeof(T));
    return value;
  }

  /// Reader side for threads that may wait (never the real-time one): a consistent copy, always.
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
