#include "rt/latency_histogram.hpp"

#include <gtest/gtest.h>

namespace qbeam::rt {
namespace {

TEST(LatencyHistogram, CountsOneMicrosecondBucketsAndOverflow) {
  LatencyHistogram<100> h;
  for (int us = 0; us < 100; ++us) {
    h.record(us * 1000 + 500);  // one sample in each bucket
  }
  h.record(250000);  // beyond the histogram
  h.record(-5);      // a clock quirk counts as zero
  EXPECT_EQ(h.samples, 102U);
  EXPECT_EQ(h.overflow, 1U);
  EXPECT_EQ(h.counts[0], 2U);
  EXPECT_EQ(h.counts[99], 1U);
  EXPECT_EQ(h.min_ns, 0);
  EXPECT_EQ(h.max_ns, 250000);
}

TEST(LatencyHistogram, QuantilesAreBucketUpperEdges) {
  LatencyHistogram<1000> h;
  for (int i = 0; i < 99; ++i) {
    h.record(3200);  // bucket 3 → reported as 4 µs
  }
  h.record(41000);  // the single slowest
  EXPECT_EQ(h.quantile_us(0.5), 4.0);
  EXPECT_EQ(h.quantile_us(0.98), 4.0);
  EXPECT_EQ(h.quantile_us(1.0), 42.0);
  EXPECT_NEAR(h.mean_us(), (99 * 3.2 + 41.0) / 100, 1e-12);
  EXPECT_EQ(LatencyHistogram<10>{}.quantile_us(0.99), 0.0);
}

}  // namespace
}  // namespace qbeam::rt
