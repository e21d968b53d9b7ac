#include "support/stall_watch.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <string>

#include "support/timing_judge.hpp"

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

TEST(TimingJudge, AMissedBoundFailsUnlessTheMachineStalledAndInconclusiveTwiceFails) {
  using V = TimingJudge::Verdict;
  EXPECT_EQ(TimingJudge::verdict(false, 0, false), V::kPass);
  EXPECT_EQ(TimingJudge::verdict(false, 3, false), V::kPass);  // a stall excuses nothing held
  EXPECT_EQ(TimingJudge::verdict(true, 0, false), V::kFail);   // the test's own failure
  EXPECT_EQ(TimingJudge::verdict(true, 0, true), V::kFail);
  EXPECT_EQ(TimingJudge::verdict(true, 1, false), V::kInconclusive);
  EXPECT_EQ(TimingJudge::verdict(true, 1, true), V::kInconclusiveTwice);
}

TEST(TimingJudge, BoundsThatHeldPassAndEveryJudgeSaysWhatItSawOfTheMachine) {
  {
    TimingJudge timing(0.01);
    timing.expect(true, "a bound that held");
    EXPECT_FALSE(timing.judge());
  }
  const auto seen = TimingJudge::timing_dir() / "seen" /
                    "TimingJudge.BoundsThatHeldPassAndEveryJudgeSaysWhatItSawOfTheMachine";
  std::ifstream in(seen);
  std::string line;
  std::getline(in, line);
  EXPECT_NE(line.find("woke at worst"), std::string::npos) << line;
}

}  // namespace
}  // namespace qbeam::test
