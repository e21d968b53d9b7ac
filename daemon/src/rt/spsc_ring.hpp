#pragma once
/// @file A bounded single-producer single-consumer ring of plain values.

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <type_traits>

namespace qbeam::rt {

template <class T, std::size_t Capacity>
class SpscRing;

/// The producer's end of an SpscRing: what the one pushing thread holds.
template <class Ring>
class SpscProducer {
 public:
  explicit SpscProducer(Ring& ring) : ring_(&ring) {}
  /// False, and a drop counted, when the ring is full. @note Real-time safe.
  template <class T>
  [[nodiscard]] bool try_push(const T& item) {
    return ring_->try_push(item);
  }
  [[nodiscard]] std::uint64_t drops() const { return ring_->drops(); }
  /// How many more items a push would take now (more may free up). @note Real-time safe.
  [[nodiscard]] std::size_t room() const { return ring_->room(); }

 private:
  Ring* ring_;
};

/// The consumer's end of an SpscRing: what the one popping thread holds.
template <class Ring>
class SpscConsumer {
 public:
  explicit SpscConsumer(Ring& ring) : ring_(&ring) {}
  /// The oldest item, or nothing. @note Real-time safe.
  [[nodiscard]] auto try_pop() { return ring_->try_pop(); }
  [[nodiscard]] std::uint64_t drops() const { return ring_->drops(); }

 private:
  Ring* ring_;
};

/// Lock-free, wait-free ring for one producer thread and one consumer thread, which each hold
/// their end (producer(), consumer()) and nothing else. Capacity is `Capacity` − 1 items (one
/// slot tells full from empty). A push into a full ring fails and is counted; nothing ever blocks
/// or allocates.
/// @note Both ends are real-time safe.
template <class T, std::size_t Capacity>
class SpscRing {
  static_assert(std::is_trivially_copyable_v<T>, "ring items are plain values");
  static_assert(Capacity >= 2 && (Capacity & (Capacity - 1)) == 0, "capacity: a power of two");

 public:
  using Producer = SpscProducer<SpscRing>;
  using Consumer = SpscConsumer<SpscRing>;
  Producer producer() { return Producer(*this); }
  Consumer consumer() { return Consumer(*this); }

  /// Pushes that failed because the ring was full (read from any thread).
  [[nodiscard]] std::uint64_t drops() const { return drops_.load(std::memory_order_relaxed); }
  static constexpr std::size_t capacity() { return Capacity - 1; }
  /// Empties the ring. Only while neither end is in use (between a producer's sessions, say).
  void clear() {
    head_.store(0, std::memory_order_relaxed);
    tail_.store(0, std::memory_order_release);
  }

 private:
  friend Producer;
  friend Consumer;

  /// Producer side. Returns false, and counts a drop, when the ring is full.
  [[nodiscard]] bool try_push(const T& item) {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    const std::size_t next = (head + 1) & kMask;
    if (next == tail_.load(std::memory_order_acquire)) {
      drops_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    slots_[head] = item;
    head_.store(next, std::memory_order_release);
    return true;
  }

  /// Producer side.
  [[nodiscard]] std::size_t room() const {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    const std::size_t tail = tail_.load(std::memory_order_acquire);
    return capacity() - ((head - tail) & kMask);
  }

  /// Consumer side.
  [[nodiscard]] std::optional<T> try_pop() {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) {
      return std::nullopt;
    }
    T item = slots_[tail];
    tail_.store((tail + 1) & kMask, std::memory_order_release);
    return item;
  }

  static constexpr std::size_t kMask = Capacity - 1;
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
  alignas(64) std::atomic<std::uint64_t> drops_{0};
  std::array<T, Capacity> slots_{};
};

}  // namespace qbeam::rt
