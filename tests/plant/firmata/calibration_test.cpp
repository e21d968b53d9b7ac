// The rig's calibration: mappings, validation that names the member, the JSON round trip.
#include "plant/firmata/calibration.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

namespace qbeam::daemon {
namespace {

constexpr double kLength = 0.40;
constexpr double kLimit = 20.0 * 3.14159265358979323846 / 180.0;

std::string error_of(const nlohmann::json& document) {
  try {
    calibration_from_json(document, kLength, kLimit);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "accepted";
}

TEST(Calibration, TwoPointsAndTablesMapReadingsToPositions) {
  Calibration c = default_calibration(kLength);
  EXPECT_DOUBLE_EQ(c.position_m(0.0), 0.0);
  EXPECT_NEAR(c.position_m(1023.0), 0.40, 1e-12);
  // A rail wired the other way round, with a table of three points.
  c = calibration_from_json({{"adc_points",
                              {{{"adc", 100}, {"position_cm", 40}},
                               {{"adc", 500}, {"position_cm", 25}},
                               {{"adc", 900}, {"position_cm", 0}}}}},
                            kLength, kLimit);
  EXPECT_NEAR(c.position_m(100.0), 0.40, 1e-12);
  EXPECT_NEAR(c.position_m(300.0), 0.325, 1e-12);
  EXPECT_NEAR(c.position_m(700.0), 0.125, 1e-12);
  EXPECT_NEAR(c.position_m(950.0), -0.03125, 1e-12);  // the end segment extends
}

TEST(Calibration, ServoCommandsAreMicrosecondsFrom544On) {
  Calibration c = default_calibration(kLength);
  EXPECT_DOUBLE_EQ(c.servo_deg(0.0), 90.0);
  EXPECT_NEAR(c.servo_deg(10.0 * 3.14159265358979323846 / 180.0), 100.0, 1e-9);
  c.sign = -1;
  c.servo_deg_per_beam_deg = 2.0;
  EXPECT_NEAR(c.servo_deg(10.0 * 3.14159265358979323846 / 180.0), 70.0, 1e-9);
  EXPECT_EQ(c.servo_wire_value(90.0), 1472);  // 544 + 1856 / 2
  EXPECT_EQ(c.servo_wire_value(0.0), 544);
  c.pulse_min_us = 400.0;
  EXPECT_EQ(c.servo_wire_value(5.0), 5);  // below 544 µs StandardFirmata takes degrees
}

// Eq. I1 read back: a rig whose linkage is 4.5:1 with the beam level at servo 93°, calibrated
// as the default's 1:1 at 90° (either sign). What the fit sees is the beam turning 1/4.5 of each
// commanded degree and 3/4.5 deg off level; the corrected calibration commands the rig's beam
// angles exactly, and its angle limit is what the servo reaches from 93° (87/4.5 = 19.3°).
TEST(Calibration, TheIdentifiedLinkageMakesCommandsTheRigsBeamAngles) {
  constexpr double kRad = 3.14159265358979323846 / 180.0;
  for (const int sign : {1, -1}) {
    SCOPED_TRACE(sign);
    Calibration c = default_calibration(kLength);
    c.sign = sign;
    const double rig_ratio = 4.5;
    const double rig_level_deg = 93.0;
    // The rig's beam angle for a servo angle, and what c commands for a beam angle.
    auto beam_rad = [&](const Calibration& cal, double commanded_rad) {
      return sign * (cal.servo_deg(commanded_rad) - rig_level_deg) / rig_ratio * kRad;
    };
    const double gain = (beam_rad(c, 5.0 * kRad) - beam_rad(c, -5.0 * kRad)) / (10.0 * kRad);
    const double offset_rad = beam_rad(c, 0.0);
    EXPECT_NEAR(gain, 1.0 / 4.5, 1e-12);
    const Calibration corrected = with_identified_linkage(c, gain, offset_rad, kLimit);
    EXPECT_NEAR(corrected.servo_deg_per_beam_deg, 4.5, 1e-12);
    EXPECT_NEAR(corrected.servo_level_deg, 93.0, 1e-12);
    for (const double deg : {-15.0, 0.0, 7.0, 19.0}) {
      EXPECT_NEAR(beam_rad(corrected, deg * kRad), deg * kRad, 1e-9) << deg;
    }
    EXPECT_DOUBLE_EQ(corrected.beam_limit_deg, 19.3);
    EXPECT_EQ(validate(corrected, kLength, kLimit), std::nullopt);
    // A linkage that reaches the configured limit keeps none of its own.
    EXPECT_DOUBLE_EQ(with_identified_linkage(c, 1.0 / 2.0, offset_rad, kLimit).beam_limit_deg, 0.0);
  }
}

TEST(Calibration, RoundTripsThroughJson) {
  Calibration c = default_calibration(kLength);
  c.points[0] = {87.0, 0.0};
  c.points[1] = {951.5, 0.40};
  c.servo_level_deg = 93.5;
  c.sign = -1;
  const Calibration back = calibration_from_json(calibration_to_json(c), kLength, kLimit);
  EXPECT_EQ(calibration_to_json(back), calibration_to_json(c));
}

TEST(Calibration, BadDocumentsNameWhatIsWrong) {
  EXPECT_NE(error_of({{"adc_points", {{{"adc", 100}, {"position_cm", 0}}}}}).find("between 2"),
            std::string::npos);
  EXPECT_NE(error_of({{"adc_points",
                       {{{"adc", 100}, {"position_cm", 0}}, {{"adc", 50}, {"position_cm", 40}}}}})
                .find("adc_points[1].adc"),
            std::string::npos);
  EXPECT_NE(error_of({{"adc_points", {{{"adc", 100}}, {{"adc", 500}, {"position_cm", 40}}}}})
                .find("adc_points[0].position_cm is missing"),
            std::string::npos);
  EXPECT_NE(
      error_of({{"adc_points",
                 {{{"adc", 2000}, {"position_cm", 0}}, {{"adc", 3000}, {"position_cm", 40}}}}})
          .find("outside 0–1023"),
      std::string::npos);
  EXPECT_NE(error_of({{"servo", {{"level_deg", 170}}}}).find("servo.level_deg"), std::string::npos);
  EXPECT_NE(error_of({{"servo", {{"sign", 0.5}}}}).find("servo.sign"), std::string::npos);
  EXPECT_NE(error_of({{"servo", {{"pulse_min_us", 3000}}}}).find("pulse_min_us"),
            std::string::npos);
  EXPECT_NE(error_of({{"servo", {{"level", 90}}}}).find("unknown member 'level'"),
            std::string::npos);
  EXPECT_NE(error_of({{"gain", 1}}).find("unknown member 'gain'"), std::string::npos);
  EXPECT_NE(error_of(nlohmann::json::array()).find("JSON object"), std::string::npos);
  EXPECT_EQ(error_of({{"servo", {{"level_deg", 95}}}}), "accepted");
}

}  // namespace
}  // namespace qbeam::daemon
