#include "qbeam/core/sensor_model.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace qbeam {
namespace {

TEST(SensorModel, QuantisesToTenBitsOverTheBeam) {
  SensorParams params;
  params.noise_m = 0.0;
  SensorModel sensor(params, 0.4, 0.001, 1);
  sensor.reset(0.2001);
  const double lsb = 0.4 / 1023.0;
  const double reading = sensor.read();
  EXPECT_NEAR(std::remainder(reading, lsb), 0.0, 1e-12);
  EXPECT_LE(std::abs(reading - 0.2001), lsb / 2 + 1e-12);
}

TEST(SensorModel, NoiseHasTheDeclaredStandardDeviation) {
  SensorParams params;
  params.noise_m = 0.002;
  params.adc_bits = 0;
  SensorModel sensor(params, 0.4, 0.001, 42);
  sensor.reset(0.2);
  double sum = 0.0;
  double sum_sq = 0.0;
  constexpr int kN = 20000;
  for (int i = 0; i < kN; ++i) {
    const double e = sensor.read() - 0.2;
    sum += e;
    sum_sq += e * e;
  }
  EXPECT_NEAR(sum / kN, 0.0, 1e-4);
  EXPECT_NEAR(std::sqrt(sum_sq / kN), 0.002, 1e-4);
}

TEST(SensorModel, ReadingsStayOnTheRail) {
  SensorParams params;
  params.noise_m = 0.05;
  SensorModel sensor(params, 0.4, 0.001, 3);
  sensor.reset(0.0);
  for (int i = 0; i < 1000; ++i) {
    const double r = sensor.read();
    ASSERT_GE(r, 0.0);
    ASSERT_LE(r, 0.4);
  }
}

TEST(SensorModel, DelayShiftsReadingsByWholePlantSteps) {
  SensorParams params;
  params.noise_m = 0.0;
  params.adc_bits = 0;
  params.delay_s = 0.003;
  SensorModel sensor(params, 0.4, 0.001, 1);
  sensor.reset(0.1);
  sensor.sample(0.11);
  sensor.sample(0.12);
  sensor.sample(0.13);
  EXPECT_DOUBLE_EQ(sensor.read(), 0.1);
  sensor.sample(0.14);
  EXPECT_DOUBLE_EQ(sensor.read(), 0.11);
}

}  // namespace
}  // namespace qbeam
