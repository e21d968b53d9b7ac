// Identification on the simulated plant with known parameters: the fit recovers each within
// 10 %, finds the stiction (breakaway three times the rolling friction), and predicts a
// validation piece it never saw. Seed 11's record; over seeds 3, 5, 7, 11, 13, 17 and 19 the
// breakaway friction misses 10 % on two (docs/MODEL.md, "Identification").
#include "qbeam/core/identification.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <utility>

namespace qbeam {
namespace {

struct Truth {
  BallBeamParams plant;
  SensorParams sensor;
  double offset_rad = 0.0;
  double command_gain = 1.0;  ///< the beam's turn per commanded radian (a linkage ratio off)
};

const IdentifiedParameter& named(const IdentificationResult& result, const std::string& key) {
  for (const auto& p : result.parameters) {
    if (p.key == key) {
      return p;
    }
  }
  throw std::runtime_error("no parameter " + key);
}

IdentificationResult identify_truth(const Truth& truth, std::uint64_t seed,
                                    const IdentifyOptions& options = {}) {
  ExcitationParams excitation;
  excitation.seed = seed;
  const IdentRecord record = record_excitation(excitation, truth.plant, truth.sensor,
                                               truth.offset_rad, seed, truth.command_gain);
  const IdentificationResult result = identify(record, BallBeamParams{}, options);
  for (const auto& p : result.parameters) {
    std::printf("%-34s %10.4f ± %8.4f %s (from %.4f)%s\n", p.key.c_str(), p.value, p.sigma,
                p.unit.c_str(), p.initial, p.excited ? "" : "  not excited");
  }
  std::printf("rms: initial %.4f cm, fit %.4f cm, validation %.4f cm; %d iterations\n",
              result.initial_rms_m * kCmPerM, result.fit_rms_m * kCmPerM,
              result.validation_rms_m * kCmPerM, result.iterations);
  return result;
}

void expect_within(const IdentificationResult& result, const std::string& key, double truth,
                   double share) {
  const IdentifiedParameter& p = named(result, key);
  EXPECT_TRUE(p.excited) << key;
  EXPECT_NEAR(p.value, truth, share * std::abs(truth)) << key << " ± " << p.sigma;
}

/// The known rig the fit is tested on: viscous 2 1/s, rolling 6 and breakaway 18 cm/s^2 (the
/// stiction), a 0.07 s servo at 200 deg/s, the beam `offset_deg` off level, and a beam that turns
/// `gain` times the angle commanded.
Truth sticky_rig(double offset_deg, double gain = 1.0) {
  Truth truth;
  truth.plant.viscous_friction_per_s = 2.0;
  truth.plant.coulomb_friction_m_s2 = 0.06;
  truth.plant.breakaway_friction_m_s2 = 0.18;
  truth.plant.servo_time_constant_s = 0.07;
  truth.plant.servo_rate_limit_rad_s = 200.0 * kRadPerDeg;
  truth.offset_rad = offset_deg * kRadPerDeg;
  truth.command_gain = gain;
  return truth;
}

TEST(Identification, RecoversEveryParameterOfAKnownPlantWithin10Percent) {
  const Truth truth = sticky_rig(1.5);
  const IdentificationResult result = identify_truth(truth, 11);
  expect_within(result, "level_offset_deg", 1.5, 0.1);
  expect_within(result, "plant.servo_time_constant_s", 0.07, 0.1);
  expect_within(result, "plant.servo_rate_limit_deg_s", 200.0, 0.1);
  expect_within(result, "plant.viscous_friction_per_s", 2.0, 0.1);
  expect_within(result, "plant.coulomb_friction_cm_s2", 6.0, 0.1);
  expect_within(result, "plant.breakaway_friction_cm_s2", 18.0, 0.1);
  expect_within(result, "sensor.noise_cm", 0.1, 0.1);
  EXPECT_GT(result.plant.breakaway_friction_m_s2, 2.0 * result.plant.coulomb_friction_m_s2);
  EXPECT_LT(result.validation_rms_m, 2.5 * truth.sensor.noise_m);
  EXPECT_LT(result.fit_rms_m, 0.5 * result.initial_rms_m);
  // A rig without a transport delay gets none: a delay that lowers the residual no more than a
  // parameter would by chance is not kept, and stays out of the profile.
  EXPECT_FALSE(named(result, "sensor.delay_s").excited) << result.delay_statistic;
  EXPECT_EQ(result.delay_s, 0.0);
}

// A board's pipeline delays what the record shows: StandardFirmata's servo takes a new pulse
// width at its next 20 ms frame, and A0 is read every few ms. Without a delay of its own the fit
// put it into the servo's lag (27 % long on the defaults with 20 ms, as on the emulated Uno);
// with one, the lag is the servo's. The delay and the lag trade off over the first tens of ms of
// a step, so the delay is held to a quarter, the lag to 10 %. Seed 13 (the fit was developed on
// seed 5: delay 17.0 ms, lag 0.0515 s).
TEST(Identification, FindsATransportDelayAndLeavesTheLagTheServos) {
  Truth truth;
  truth.sensor.delay_s = 0.02;
  const IdentificationResult result = identify_truth(truth, 13);
  std::printf("delay %.4f s, statistic %.1f\n", result.delay_s, result.delay_statistic);
  EXPECT_TRUE(named(result, "sensor.delay_s").excited);
  EXPECT_GT(result.delay_statistic, 100.0);
  expect_within(result, "sensor.delay_s", 0.02, 0.25);
  expect_within(result, "plant.servo_time_constant_s", 0.05, 0.1);
  expect_within(result, "plant.servo_rate_limit_deg_s", 300.0, 0.1);
  expect_within(result, "plant.viscous_friction_per_s", 4.0, 0.1);
  expect_within(result, "sensor.noise_cm", 0.1, 0.1);
  EXPECT_LT(result.validation_rms_m, 2.5 * truth.sensor.noise_m);
}

// The linkage ratio from the ball's acceleration under the excitation's known steps (eq. I1): a
// calibration whose ratio is off makes the beam turn command_gain times what is commanded, and the
// fit finds that factor. How close it comes (docs/MODEL.md, "The linkage"):
// - without rolling friction, within 1 %;
// - with the stiction of the first test (rolling 6, breakaway 18 cm/s^2), which trades off against
//   the gain, within 6 % for a ratio a fifth off either way (gains 0.8 and 1.25);
// - a 4.5:1 linkage calibrated as the default 1:1 (gain 1/4.5: the excitation's LQR drives the
//   ball with under a quarter of its gain) within 30 %, and the record taken again with that
//   correction within 6 % of the rest: what qbeamd commission does.
// Seeds 3, 5, 7 and 8, none used before; the level offset within 10 % (but on the first record
// 4.5 times off, where it is 26 % off and the second record takes it).
/// The linkage tests' rig: the first test's, the beam 0.8 deg off level the other way.
Truth linkage_rig(double gain) { return sticky_rig(-0.8, gain); }

/// The fitted gain, checked to lie `within` its share of the truth; the level offset and the
/// residual too when `whole` (a record far off is only the first of two).
double fitted_gain(const Truth& truth, std::uint64_t seed, double within, bool whole = true) {
  IdentifyOptions options;
  options.fit_gain = true;
  const IdentificationResult result = identify_truth(truth, seed, options);
  const double gain = truth.command_gain;
  std::printf("gain %.4f: fitted %.4f (%+.2f %%)\n", gain, result.command_gain,
              100.0 * (result.command_gain / gain - 1.0));
  EXPECT_TRUE(named(result, "command_gain").excited);
  EXPECT_NEAR(result.command_gain, gain, within * gain);
  if (whole) {
    expect_within(result, "level_offset_deg", truth.offset_rad * kDegPerRad, 0.1);
    EXPECT_LT(result.validation_rms_m, 2.5 * truth.sensor.noise_m);
  }
  return result.command_gain;
}

TEST(Identification, FindsTheLinkageWithinAPercentWithoutRollingFriction) {
  Truth truth = linkage_rig(0.8);
  truth.plant.coulomb_friction_m_s2 = 0.0;
  truth.plant.breakaway_friction_m_s2 = 0.0;
  (void)fitted_gain(truth, 3, 0.01);
}

TEST(Identification, FindsTheLinkageWithinSixPercentWithStiction) {
  for (const auto& [gain, seed] :
       {std::pair{0.8, std::uint64_t{3}}, std::pair{1.25, std::uint64_t{5}}}) {
    SCOPED_TRACE("gain " + std::to_string(gain));
    (void)fitted_gain(linkage_rig(gain), seed, 0.06);
  }
}

TEST(Identification, ALinkageFourAndAHalfTimesOffComesWithinSixPercentOnTheSecondRecord) {
  const double first = fitted_gain(linkage_rig(1.0 / 4.5), 7, 0.30, false);
  (void)fitted_gain(linkage_rig(1.0 / 4.5 / first), 8, 0.06);
}

// Centring before the record on a rig whose linkage the calibration understates fourfold (the
// beam turns a quarter of each commanded degree: a 4:1 linkage calibrated 1:1), with the stickiest
// rig of docs/BENCH.md's commissioning table (viscous 6 1/s, rolling 20 and breakaway 35 cm/s^2,
// lag 0.03 s, 500 deg/s) and a 25 ms delay, the ball starting at the 0 cm end stop: the LQR alone
// keeps it creeping a centimetre off the middle for the whole 30 s (as the emulated Uno's sticky
// rigs did), so centre() scales its angle up while the ball stays put off the middle.
int periods_to_centre(double max_boost, double& boost) {
  BallBeamParams truth;
  truth.viscous_friction_per_s = 6.0;
  truth.coulomb_friction_m_s2 = 0.20;
  truth.breakaway_friction_m_s2 = 0.35;
  truth.servo_time_constant_s = 0.03;
  truth.servo_rate_limit_rad_s = 500.0 * kRadPerDeg;
  SensorParams sensor;
  sensor.delay_s = 0.025;
  SimulatedRig rig(truth, sensor, 3);
  rig.place_ball(0.0);
  ExcitationParams params;
  params.centre_max_boost = max_boost;
  Excitation excitation(params, BallBeamParams{}, sensor);
  int k = 0;
  for (; !excitation.centred() && k < excitation.centre_timeout_periods(); ++k) {
    rig.advance(params.period_s, 0.25 * excitation.centre(rig.measure()));
  }
  boost = excitation.boost();
  return excitation.centred() ? k : -1;
}

TEST(Excitation, CentringScalesTheLqrUpWhenTheBallStaysPutOffTheMiddle) {
  double boost = 0.0;
  EXPECT_EQ(periods_to_centre(1.0, boost), -1) << "centred without scaling";
  EXPECT_EQ(boost, 1.0);
  const int periods = periods_to_centre(6.0, boost);
  std::printf("centred in %d periods, the LQR's angle scaled %.2f times\n", periods, boost);
  EXPECT_GT(periods, 0);
  EXPECT_GT(boost, 1.0);
}

// Without fit_gain the gain is held at 1 and is not among the parameters.
TEST(Identification, HoldsTheGainAtOneUnlessAskedToFitIt) {
  Truth truth;
  truth.command_gain = 0.9;
  const IdentificationResult result = identify_truth(truth, 3);
  EXPECT_EQ(result.command_gain, 1.0);
  for (const auto& p : result.parameters) {
    EXPECT_NE(p.key, "command_gain");
  }
}

TEST(Identification, RefusesARecordItCannotFitNamingWhy) {
  IdentRecord record;
  record.period_s = 0.02;
  record.position_m.assign(100, 0.2);
  record.command_rad.assign(99, 0.0);
  EXPECT_THROW(
      {
        try {
          (void)identify(record, BallBeamParams{});
        } catch (const std::invalid_argument& e) {
          EXPECT_STREQ(e.what(), "the record has 100 readings but 99 commands");
          throw;
        }
      },
      std::invalid_argument);
  record.command_rad.assign(100, 0.0);
  try {
    (void)identify(record, BallBeamParams{});
    ADD_FAILURE() << "a 2 s record was fitted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("too few"), std::string::npos) << e.what();
  }
  record.position_m.assign(3000, 0.2);
  record.command_rad.assign(3000, 0.0);
  record.position_m[17] = std::nan("");
  try {
    (void)identify(record, BallBeamParams{});
    ADD_FAILURE() << "a NaN was fitted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "row 17 of the record is not a number");
  }
}

}  // namespace
}  // namespace qbeam
