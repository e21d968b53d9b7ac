#pragma once
/// @file The rig's calibration: ADC reading → ball position, beam angle → servo command.

#include <array>
#include <cstddef>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>

namespace qbeam::daemon {

/// One calibration point of the position sensor.
struct AdcPoint {
  double adc = 0.0;         ///< 10-bit reading, 0–1023
  double position_m = 0.0;  ///< where the ball was
};

/// Fixed-size, so that it crosses to the loop by copy.
struct Calibration {
  static constexpr std::size_t kMaxPoints = 16;
  /// Two points: linear; more: piecewise linear. Strictly increasing in adc; the position may
  /// fall (a rail wired the other way round). Beyond the end points the end segments extend.
  std::array<AdcPoint, kMaxPoints> points{};
  std::size_t point_count = 2;
  double servo_level_deg = 90.0;        ///< servo position with the beam level
  double servo_deg_per_beam_deg = 1.0;  ///< linkage ratio
  int sign = 1;                         ///< +1: a larger servo angle lowers the far (x = L) end
  double pulse_min_us = 544.0;          ///< servo pulse at 0° (the Servo library's default)
  double pulse_max_us = 2400.0;         ///< servo pulse at 180°
  /// The beam tilt the servo reaches each way from level, when the linkage cannot reach the
  /// configured plant.angle_limit_deg; 0: it reaches that. The daemon's angle limit is the
  /// smaller of the two.
  double beam_limit_deg = 0.0;

  /// Ball position for a reading, m. @note Real-time safe.
  [[nodiscard]] double position_m(double adc) const;
  /// Servo position for a beam angle, degrees, clamped to 0–180. @note Real-time safe.
  [[nodiscard]] double servo_deg(double beam_angle_rad) const;
  /// What StandardFirmata is sent for a servo position: µs when the pulse is 544 µs or more (its
  /// analogWrite takes such values as a pulse width: 0.1° resolution), whole degrees below.
  /// @note Real-time safe.
  [[nodiscard]] int servo_wire_value(double servo_deg) const;
};

/// 0 → 0 cm, 1023 → the beam's length; servo level at 90°, ratio 1.
Calibration default_calibration(double beam_length_m);

/// The beam tilt, degrees each way, that the servo's 0–180° allows from its level through the
/// linkage.
[[nodiscard]] double reachable_beam_deg(const Calibration& calibration);
/// The angle limit the rig can hold: the configured one, or the calibration's smaller one.
[[nodiscard]] double effective_angle_limit_rad(const Calibration& calibration,
                                               double configured_rad);

/// The calibration corrected by what an identification on the rig found (docs/MODEL.md, eq. I1):
/// the beam turned `command_gain` times the angle commanded through `c`, plus `level_offset_rad`.
/// The linkage ratio becomes servo_deg_per_beam_deg / command_gain (to 0.001), the level moves by
/// the offset's servo degrees (to 0.01°), and beam_limit_deg is what the servo then reaches (tenths
/// of a degree, rounded down) when that is short of `configured_limit_rad`, else 0. Check it with
/// validate().
[[nodiscard]] Calibration with_identified_linkage(Calibration c, double command_gain,
                                                  double level_offset_rad,
                                                  double configured_limit_rad);

/// A linkage ratio an identification finds within this share of the calibration's is left as it
/// is: the fit's own error on a rig with friction is 2–4 % (docs/MODEL.md, "The linkage").
inline constexpr double kLinkageTolerance = 0.05;
/// A level offset it finds within this is left as it is.
inline constexpr double kLevelToleranceDeg = 0.2;

/// What a rig's identification found of its linkage (eq. I1), and the calibration it corrects.
struct IdentifiedLinkage {
  double command_gain = 1.0;
  double level_offset_rad = 0.0;
  Calibration before;
  /// with_identified_linkage(before, …) when `corrected`, else `before`.
  Calibration after;
  /// The gain more than kLinkageTolerance from 1, or the level more than kLevelToleranceDeg off.
  bool corrected = false;
};
[[nodiscard]] IdentifiedLinkage identified_linkage(const Calibration& before, double command_gain,
                                                   double level_offset_rad,
                                                   double configured_limit_rad);
/// identification.json's "linkage": command_gain, level_offset_deg, corrected, before, after.
nlohmann::json linkage_to_json(const IdentifiedLinkage& linkage);
/// What the fit found: "the beam turned 0.497 of each commanded degree, -0.51 deg off level at 0".
std::string linkage_found_text(const IdentifiedLinkage& linkage);
/// What a correction changes: "1.00 -> 2.01 servo degrees per beam degree, level 90.0 -> 91.0
/// deg", and the angle limit when the corrected servo reaches less than the configured one.
std::string linkage_change_text(const IdentifiedLinkage& linkage);

/// The sentence naming what is wrong, or nothing. The servo must reach ± the effective angle
/// limit (`configured_limit_rad`, or the calibration's smaller beam_limit_deg).
std::optional<std::string> validate(const Calibration& calibration, double beam_length_m,
                                    double configured_limit_rad);

/// {"adc_points":[{"adc":..,"position_cm":..},..],"servo":{"level_deg","deg_per_beam_deg",
/// "sign","pulse_min_us","pulse_max_us"}}
nlohmann::json calibration_to_json(const Calibration& calibration);
/// Throws std::invalid_argument naming the member that is missing, mistyped or out of range.
Calibration calibration_from_json(const nlohmann::json& document, double beam_length_m,
                                  double angle_limit_rad);

/// A saved calibration (calibration.json in the state directory), or nothing when the file does
/// not exist. Throws std::runtime_error naming the file and what is wrong with it.
std::optional<Calibration> load_calibration(const std::filesystem::path& file, double beam_length_m,
                                            double angle_limit_rad);

}  // namespace qbeam::daemon
