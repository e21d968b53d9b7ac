#include "rt/seqlock.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <iostream>
#include <thread>
#include <vector>

namespace qbeam::rt {
namespace {

struct Snapshot {
  std::uint64_t a = 0;
  std::uint64_t b = 0;
  std::uint64_t sum = 0;  // = a + b in every consistent copy
  double ratio = 0.0;     // = a / (b + 1)
  std::uint32_t small = 0;
};

TEST(Seqlock, ReadsWhatWasWritten) {
  Seqlock<Snapshot> lock;
  EXPECT_EQ(lock.version(), 1U);
  lock.write(Snapshot{3, 4, 7, 0.6, 9});
  const auto copy = lock.try_read();
  ASSERT_TRUE(copy.has_value());
  EXPECT_EQ(copy->sum, 7U);
  EXPECT_EQ(copy->small, 9U);
  EXPECT_EQ(lock.version(), 2U);
}

TEST(Seqlock, ReadersNeverSeeATornValueWhileTheWriterRuns) {
  Seqlock<Snapshot> lock;
  std::atomic<bool> stop{false};
  std::atomic<long> torn{0};
  std::atomic<long> reads{0};
  std::vector<std::thread> readers;
  for (int r = 0; r < 2; ++r) {
    readers.emplace_back([&] {
      std::uint64_t last_a = 0;
      while (!stop.load(std::memory_order_relaxed)) {
        if (auto s = lock.try_read()) {
          const bool consistent =
              s->sum == s->a + s->b &&
              s->ratio == static_cast<double>(s->a) / static_cast<double>(s->b + 1) &&
              s->a >= last_a;
          torn += consistent ? 0 : 1;
          last_a = s->a;
          ++reads;
        }
      }
    });
  }
  // A hostile writer: bursts of back-to-back writes, with a pause now and then (as a loop
  // between periods) so that readers also get through.
  std::uint64_t i = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while ((i < 300000 || reads.load() < 1000) && std::chrono::steady_clock::now() < deadline) {
    ++i;
    const std::uint64_t b = i * 7 % 1000;
    lock.write(Snapshot{i, b, i + b, static_cast<double>(i) / static_cast<double>(b + 1),
                        static_cast<std::uint32_t>(i)});
    if (i % 64 == 0) {
      std::this_thread::sleep_for(std::chrono::microseconds(1));
    }
  }
  stop = true;
  for (auto& t : readers) {
    t.join();
  }
  EXPECT_EQ(torn.load(), 0);
  EXPECT_GE(reads.load(), 1000);
  EXPECT_EQ(lock.try_read()->a, i);
}

// read() is for readers that may wait: against a writer that publishes in bursts (back-to-back
// copies with short pauses, where try_read() gives up now and then) it returns only values the
// writer wrote, never a default in place of a lost race.
TEST(Seqlock, ReadWaitsOutWritesInProgressAndNeverInventsAValue) {
  struct Wide {
    std::array<std::uint64_t, 64> words{};
  };
  Seqlock<Wide> lock;
  Wide first;
  first.words.fill(1);
  lock.write(first);
  std::atomic<bool> stop{false};
  std::thread writer([&] {
    Wide value;
    for (std::uint64_t i = 2; !stop.load(std::memory_order_relaxed); ++i) {
      value.words.fill(i);
      lock.write(value);
      if (i % 16 == 0) {
        std::this_thread::sleep_for(std::chrono::microseconds(1));
      }
    }
  });
  while (lock.version() < 100) {  // the writer is running and bursting before the reads begin
    std::this_thread::yield();
  }
  long gave_up = 0;
  long bad = 0;
  std::uint64_t last = 1;
  constexpr int kReads = 5000;
  for (int n = 0; n < kReads; ++n) {
    gave_up += lock.try_read(1).has_value() ? 0 : 1;
    const Wide copy = lock.read();
    const bool uniform = std::all_of(copy.words.begin(), copy.words.end(),
                                     [&](std::uint64_t w) { return w == copy.words[0]; });
    bad += uniform && copy.words[0] >= last ? 0 : 1;
    last = copy.words[0];
  }
  stop = true;
  writer.join();
  std::cout << "[          ] try_read(1) gave up " << gave_up << " of " << kReads << " times\n";
  EXPECT_EQ(bad, 0);
  EXPECT_GT(last, 1U);  // the reads saw the writer's values, not only the first
}

}  // namespace
}  // namespace qbeam::rt
