#include "rt/spsc_ring.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <thread>

namespace qbeam::rt {
namespace {

TEST(SpscRing, IsFirstInFirstOutAndCountsDropsWhenFull) {
  SpscRing<int, 4> ring;  // holds 3
  auto in = ring.producer();
  auto out = ring.consumer();
  EXPECT_TRUE(in.try_push(1));
  EXPECT_TRUE(in.try_push(2));
  EXPECT_TRUE(in.try_push(3));
  EXPECT_FALSE(in.try_push(4));
  EXPECT_EQ(ring.drops(), 1U);
  EXPECT_EQ(out.try_pop(), 1);
  EXPECT_TRUE(in.try_push(5));
  EXPECT_EQ(out.try_pop(), 2);
  EXPECT_EQ(out.try_pop(), 3);
  EXPECT_EQ(out.try_pop(), 5);
  EXPECT_FALSE(out.try_pop().has_value());
}

TEST(SpscRing, TellsTheProducerItsRoomAndEmptiesWhenCleared) {
  SpscRing<int, 8> ring;  // holds 7
  auto in = ring.producer();
  auto out = ring.consumer();
  EXPECT_EQ(in.room(), 7U);
  for (int i = 0; i < 5; ++i) {
    EXPECT_TRUE(in.try_push(i));
  }
  EXPECT_EQ(in.room(), 2U);
  EXPECT_EQ(out.try_pop(), 0);
  EXPECT_EQ(in.room(), 3U);
  for (int i = 5; i < 8; ++i) {
    EXPECT_TRUE(in.try_push(i));  // across the end of the slots
  }
  EXPECT_EQ(in.room(), 0U);
  ring.clear();
  EXPECT_EQ(in.room(), 7U);
  EXPECT_FALSE(out.try_pop().has_value());
  EXPECT_TRUE(in.try_push(42));
  EXPECT_EQ(out.try_pop(), 42);
}

struct Item {
  std::uint64_t sequence;
  std::uint64_t check;  // = ~sequence: a torn item would not match
};

TEST(SpscRing, HostileProducerAndConsumerLoseNothingUncounted) {
  // The producer pushes in bursts as fast as it can; the consumer stalls at random. Every item
  // arrives intact and in order, or was counted as dropped.
  constexpr std::uint64_t kItems = 200000;
  SpscRing<Item, 256> ring;
  auto in = ring.producer();
  auto out = ring.consumer();
  std::uint64_t pushed = 0;
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kItems; ++i) {
      if (in.try_push(Item{i, ~i})) {
        ++pushed;
      }
      if (i % 4096 == 0) {
        std::this_thread::yield();
      }
    }
  });
  std::uint64_t received = 0;
  std::uint64_t last = 0;
  bool first = true;
  bool ordered = true;
  bool intact = true;
  std::uint64_t spins = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    if (auto item = out.try_pop()) {
      intact = intact && item->check == ~item->sequence;
      ordered = ordered && (first || item->sequence > last);
      first = false;
      last = item->sequence;
      ++received;
      if ((++spins & 1023U) == 0) {
        std::this_thread::sleep_for(std::chrono::microseconds(50));  // a slow consumer
      }
    } else if (!producer.joinable()) {
      break;
    } else if (received + ring.drops() == kItems) {
      producer.join();
    }
  }
  if (producer.joinable()) {
    producer.join();
  }
  while (auto item = out.try_pop()) {
    ++received;
  }
  EXPECT_TRUE(intact);
  EXPECT_TRUE(ordered);
  EXPECT_EQ(received, pushed);
  EXPECT_EQ(received + ring.drops(), kItems);
  EXPECT_GT(received, 0U);
}

}  // namespace
}  // namespace qbeam::rt
