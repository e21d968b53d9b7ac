// The telemetry history: the newest samples kept, readers after a sequence number, waits that
// end with a new sample or at shutdown.
#include "supervisor/telemetry_history.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "support/timing_judge.hpp"

namespace qbeam::daemon {
namespace {

using namespace std::chrono_literals;

std::vector<TelemetrySample> samples(std::uint64_t first, std::uint64_t count) {
  std::vector<TelemetrySample> out(count);
  for (std::uint64_t i = 0; i < count; ++i) {
    out[i].sequence = first + i;
  }
  return out;
}

TEST(TelemetryHistory, KeepsTheNewestAndServesWhatCameAfterASequence) {
  TelemetryHistory history;
  history.append(samples(1, 10), 5);
  EXPECT_EQ(history.newest_sequence(), 10U);
  const auto newest = history.after(std::nullopt, 3, 0ms);
  ASSERT_EQ(newest.size(), 3U);
  EXPECT_EQ(newest.front().sequence, 8U);
  const auto later = history.after(7, 100, 0ms);
  ASSERT_EQ(later.size(), 3U);
  EXPECT_EQ(later.front().sequence, 8U);
  EXPECT_EQ(history.after(2, 100, 0ms).front().sequence, 6U);  // 1-5 are gone
}

TEST(TelemetryHistory, AWaitEndsWithANewSampleOrAtClose) {
  TelemetryHistory history;
  history.append(samples(1, 1), 100);
  std::thread writer([&] {
    std::this_thread::sleep_for(20ms);
    history.append(samples(2, 1), 100);
  });
  const auto got = history.after(1, 10, 5s);
  writer.join();
  ASSERT_EQ(got.size(), 1U);
  EXPECT_EQ(got.front().sequence, 2U);
  std::thread closer([&] {
    std::this_thread::sleep_for(20ms);
    history.close();
  });
  test::TimingJudge timing(1.0);  // the close comes 20 ms in; a 5 s bound
  const auto start = std::chrono::steady_clock::now();
  EXPECT_TRUE(history.after(2, 10, 10s).empty());
  closer.join();
  const double took_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  timing.expect(took_s < 5.0,
                "the wait ended within 5 s of a close 20 ms in (" + std::to_string(took_s) + " s)");
  QBEAM_TIMING_VERDICT(timing);
}

}  // namespace
}  // namespace qbeam::daemon
