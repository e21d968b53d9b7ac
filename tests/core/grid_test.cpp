#include "qbeam/core/grid.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <vector>

namespace qbeam {
namespace {

TEST(Grid1D, ThePapersFiveLevelsOfEightCentimetres) {
  const Grid1D grid(0.0, 40.0, 5);
  EXPECT_DOUBLE_EQ(grid.width(), 8.0);
  EXPECT_EQ(grid.index(0.0), 0);
  EXPECT_EQ(grid.index(7.999), 0);
  EXPECT_EQ(grid.index(8.0), 1);
  EXPECT_EQ(grid.index(20.0), 2);  // the goal state is the third
  EXPECT_EQ(grid.index(40.0), 4);  // the upper edge belongs to the last level
  EXPECT_DOUBLE_EQ(grid.centre(2), 20.0);
  EXPECT_DOUBLE_EQ(grid.edge(0), 0.0);
  EXPECT_DOUBLE_EQ(grid.edge(5), 40.0);
}

TEST(Grid1D, OutOfRangeValuesClamp) {
  const Grid1D grid(-1.0, 1.0, 4);
  EXPECT_EQ(grid.index(-5.0), 0);
  EXPECT_EQ(grid.index(5.0), 3);
  EXPECT_EQ(grid.index(std::numeric_limits<double>::quiet_NaN()), 0);
  EXPECT_EQ(grid.index(-std::numeric_limits<double>::infinity()), 0);
  EXPECT_EQ(grid.index(std::numeric_limits<double>::infinity()), 3);
}

TEST(Grid1D, RefusesAnEmptyRange) {
  EXPECT_THROW(Grid1D(1.0, 1.0, 3), std::invalid_argument);
  EXPECT_THROW(Grid1D(0.0, 1.0, 0), std::invalid_argument);
}

TEST(StateGrid, FlattensRowMajorAndRecoversLevels) {
  const std::array<Grid1D, 2> dims{Grid1D(0.0, 40.0, 5), Grid1D(-30.0, 30.0, 3)};
  const StateGrid grid(dims);
  EXPECT_EQ(grid.size(), 15);
  const std::array<double, 2> point{21.0, 25.0};
  const int flat = grid.index(point);
  EXPECT_EQ(flat, 2 * 3 + 2);
  EXPECT_EQ(grid.level(flat, 0), 2);
  EXPECT_EQ(grid.level(flat, 1), 2);
  EXPECT_DOUBLE_EQ(grid.centre(flat, 0), 20.0);
  EXPECT_DOUBLE_EQ(grid.centre(flat, 1), 20.0);
}

TEST(Linspace, ThePapersTenAnglesHaveNoZero) {
  std::vector<double> angles(10);
  linspace(-20.0, 20.0, angles);
  EXPECT_DOUBLE_EQ(angles.front(), -20.0);
  EXPECT_DOUBLE_EQ(angles.back(), 20.0);
  EXPECT_NEAR(angles[4], -20.0 / 9.0, 1e-12);
  EXPECT_NEAR(angles[5], 20.0 / 9.0, 1e-12);
  for (double a : angles) {
    EXPECT_GT(std::abs(a), 2.0);
  }
}

}  // namespace
}  // namespace qbeam
