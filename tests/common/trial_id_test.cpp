#include "common/trial_id.hpp"

#include <gtest/gtest.h>

namespace qbeam::daemon {
namespace {

TEST(TrialId, SessionAndOneBasedTrialInFourDigitsEach) {
  EXPECT_EQ(trial_id(1, 3), "s0001-t0003");
  EXPECT_EQ(trial_id(1234, 20), "s1234-t0020");
  EXPECT_TRUE(valid_trial_id(trial_id(7, 9)));
}

TEST(TrialId, OnlyTheFormIsValid) {
  for (const char* bad : {"", "s0001-t001", "s0001t00001", "x0001-t0001", "s000a-t0001",
                          "s0001-t0001.csv", "../../etc/passwd"}) {
    EXPECT_FALSE(valid_trial_id(bad)) << bad;
  }
}

}  // namespace
}  // namespace qbeam::daemon
