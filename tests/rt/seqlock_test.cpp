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

TEST(SeqlockArray, SaysWhetherItCopiedFoundNothingNewOrMetAWrite) {
  SeqlockArray table(16);
  table.write([](std::size_t i) { return i * 3; });
  std::vector<std::uint64_t> out(16, 99);
  std::uint64_t version = SeqlockArray::kNoVersion;
  ASSERT_EQ(table.try_read(out, version), ReadOutcome::kCopied);
  EXPECT_EQ(version, 1U);
  EXPECT_EQ(out[5], 15U);
  out.assign(16, 99);
  EXPECT_EQ(table.try_read(out, version), ReadOutcome::kUnchanged);
  EXPECT_EQ(out[5], 99U);  // untouched

  // A write held halfway: every attempt meets it, and the caller is told so.
  std::atomic<bool> halfway{false};
  std::atomic<bool> release{false};
  std::thread writer([&] {
    table.write([&](std::size_t i) {
      if (i == 8) {
        halfway = true;
        while (!release.load()) {
          std::this_thread::yield();
        }
      }
      return i * 5;
    });
  });
  while (!halfway.load()) {
    std::this_thread::yield();
  }
  EXPECT_EQ(table.try_read(out, version, 100), ReadOutcome::kBusy);
  EXPECT_EQ(version, 1U);
  release = true;
  writer.join();
  EXPECT_EQ(table.read(out), 2U);
  EXPECT_EQ(out[8], 40U);
}

// The fine preset's Q table (7 995 values and as many visit counts) republished by a hostile
// writer: bursts of back-to-back writes with random pauses; two readers verify every copy they
// are given. Each word carries its generation and its index, and the last one a checksum of the
// rest, so a copy mixing two writes, or holding a word no write wrote, is caught.
TEST(SeqlockArray, ReadersNeverGetATornCopyOfALargeTable) {
  constexpr std::size_t kWords = 2 * 7995;
  SeqlockArray table(kWords);
  auto word = [](std::uint64_t generation, std::size_t i) {
    return (generation << 20U) | static_cast<std::uint64_t>(i);
  };
  auto publish = [&](std::uint64_t generation) {
    std::uint64_t sum = 0;
    table.write([&](std::size_t i) {
      if (i + 1 == kWords) {
        return sum;
      }
      const std::uint64_t w = word(generation, i);
      sum += w;
      return w;
    });
  };
  publish(1);
  std::atomic<bool> stop{false};
  std::atomic<long> copies{0};
  std::atomic<long> busy{0};
  std::atomic<long> bad{0};
  auto verify = [&](const std::vector<std::uint64_t>& out) {
    const std::uint64_t generation = out[0] >> 20U;
    std::uint64_t sum = 0;
    bool ok = generation >= 1;
    for (std::size_t i = 0; i + 1 < kWords; ++i) {
      ok = ok && out[i] == word(generation, i);
      sum += out[i];
    }
    bad += ok && out[kWords - 1] == sum ? 0 : 1;
    ++copies;
  };
  std::vector<std::thread> readers;
  for (int r = 0; r < 2; ++r) {
    readers.emplace_back([&, r] {
      std::vector<std::uint64_t> out(kWords);
      std::uint64_t version = SeqlockArray::kNoVersion;
      while (!stop.load(std::memory_order_relaxed)) {
        if (r == 0) {
          table.read(out);  // the waiting reader: always whole
          verify(out);
          continue;
        }
        switch (table.try_read(out, version, 1)) {
          case ReadOutcome::kCopied:
            verify(out);
            break;
          case ReadOutcome::kBusy:
            ++busy;
            version = SeqlockArray::kNoVersion;
            break;
          case ReadOutcome::kUnchanged:
            break;
        }
      }
    });
  }
  std::uint64_t generation = 1;
  std::uint64_t seed = 12345;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while ((generation < 3000 || copies.load() < 300) &&
         std::chrono::steady_clock::now() < deadline) {
    const auto write_start = std::chrono::steady_clock::now();
    publish(++generation);
    const auto write_time = std::chrono::steady_clock::now() - write_start;
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    if ((seed >> 60U) == 0) {  // one write in 16: a pause, as a loop between periods
      std::this_thread::sleep_for(std::chrono::microseconds(20));
    }
    // The loop publishes at most once a period, and a period is longer than a copy: the writer
    // rests as long as its write took. Back-to-back writes under clang's TSan (about 10 ms a write
    // of this table on a loaded 2-core VM) left the readers 37 whole copies in 20 s; readers still
    // meet writes millions of times (the busy count).
    std::this_thread::sleep_for(write_time);
  }
  stop = true;
  for (auto& t : readers) {
    t.join();
  }
  std::cout << "[          ] " << generation << " writes, " << copies.load() << " copies verified, "
            << busy.load() << " try_read(1) met a write\n";
  EXPECT_EQ(bad.load(), 0);
  EXPECT_GE(copies.load(), 300);
}

}  // namespace
}  // namespace qbeam::rt
