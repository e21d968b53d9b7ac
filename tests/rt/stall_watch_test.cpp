#include "support/stall_watch.hpp"

#include <gtest/gtest.h>

#include <cstdint>

namespace qbeam::test {
namespace {

constexpr std::int64_t kMs = 1'000'000;

TEST(LostTimeWindow, OneWakeUpLaterThanTheWindowFillsIt) {
  // A CPU descheduled for 69 ms: the watch thread's one late wake-up spans more than the window.
  LostTimeWindow lost(10 * kMs);
  lost.add(100 * kMs, 169 * kMs);
  EXPECT_EQ(lost.lost_ns(169 * kMs), 10 * kMs);
}

TEST(LostTimeWindow, ShortStallsCloseTogetherAddUpAndSpreadOnesDoNot) {
  LostTimeWindow close(10 * kMs);
  close.add(0, 4 * kMs);
  close.add(6 * kMs, 10 * kMs);
  EXPECT_EQ(close.lost_ns(10 * kMs), 8 * kMs);
  LostTimeWindow spread(10 * kMs);
  spread.add(0, 4 * kMs);
  spread.add(20 * kMs, 24 * kMs);
  EXPECT_EQ(spread.lost_ns(24 * kMs), 4 * kMs);
}

TEST(LostTimeWindow, ASpanCountsOnlyForThePartInsideTheWindow) {
  LostTimeWindow lost(10 * kMs);
  lost.add(0, 6 * kMs);
  EXPECT_EQ(lost.lost_ns(12 * kMs), 4 * kMs);  // (2, 12] holds 2..6
  EXPECT_EQ(lost.lost_ns(16 * kMs), 0);
  lost.add(16 * kMs, 17 * kMs);
  lost.clear();
  EXPECT_EQ(lost.lost_ns(17 * kMs), 0);
}

}  // namespace
}  // namespace qbeam::test
