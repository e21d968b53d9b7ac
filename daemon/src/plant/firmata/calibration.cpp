#include "plant/firmata/calibration.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "common/text_format.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;
constexpr double kAdcMax = 1023.0;
constexpr double kServoMaxDeg = 180.0;
constexpr int kPulseAsMicroseconds = 544;  // StandardFirmata: analogWrite values from here are µs

double member_number(const json& object, const char* path, const char* key) {
  const auto it = object.find(key);
  if (it == object.end()) {
    throw std::invalid_argument(std::string(path) + key + " is missing");
  }
  if (!it->is_number()) {
    throw std::invalid_argument(std::string(path) + key + " must be a number");
  }
  const double value = it->get<double>();
  if (!std::isfinite(value)) {
    throw std::invalid_argument(std::string(path) + key + " must be finite");
  }
  return value;
}

}  // namespace

double Calibration::position_m(double adc) const {
  // Segment k joins points k and k+1; readings beyond the ends use the end segments.
  std::size_t k = 0;
  while (k + 2 < point_count && adc > points[k + 1].adc) {
    ++k;
  }
  const AdcPoint& a = points[k];
  const AdcPoint& b = points[k + 1];
  return a.position_m + (adc - a.adc) * (b.position_m - a.position_m) / (b.adc - a.adc);
}

double Calibration::servo_deg(double beam_angle_rad) const {
  const double deg = servo_level_deg + static_cast<double>(sign) * servo_deg_per_beam_deg *
                                           beam_angle_rad * kDegPerRad;
  return std::clamp(deg, 0.0, kServoMaxDeg);
}

int Calibration::servo_wire_value(double servo_deg) const {
  const double pulse_us = pulse_min_us + (pulse_max_us - pulse_min_us) * servo_deg / kServoMaxDeg;
  if (pulse_us >= kPulseAsMicroseconds) {
    return static_cast<int>(std::lround(pulse_us));
  }
  return static_cast<int>(std::lround(servo_deg));
}

Calibration default_calibration(double beam_length_m) {
  Calibration c;
  c.points[0] = {0.0, 0.0};
  c.points[1] = {kAdcMax, beam_length_m};
  c.point_count = 2;
  return c;
}

double reachable_beam_deg(const Calibration& c) {
  return std::min(c.servo_level_deg, kServoMaxDeg - c.servo_level_deg) / c.servo_deg_per_beam_deg;
}

double effective_angle_limit_rad(const Calibration& c, double configured_rad) {
  return c.beam_limit_deg > 0.0 ? std::min(configured_rad, c.beam_limit_deg / kDegPerRad)
                                : configured_rad;
}

Calibration with_identified_linkage(Calibration c, double command_gain, double level_offset_rad,
                                    double configured_limit_rad) {
  // The beam's angle for a command u: s (servo - L_rig) / R_rig with servo = L + s R u, so
  // gain = R / R_rig and offset = s (L - L_rig) / R_rig.
  // Rounded to what a person reads: a thousandth of the ratio, a hundredth of a servo degree.
  c.servo_deg_per_beam_deg = std::round(c.servo_deg_per_beam_deg / command_gain * 1e3) / 1e3;
  c.servo_level_deg =
      std::clamp(std::round((c.servo_level_deg - static_cast<double>(c.sign) * level_offset_rad *
                                                     kDegPerRad * c.servo_deg_per_beam_deg) *
                            1e2) /
                     1e2,
                 0.0, kServoMaxDeg);
  c.beam_limit_deg = 0.0;
  const double reach_deg = reachable_beam_deg(c);
  if (reach_deg < configured_limit_rad * kDegPerRad) {
    c.beam_limit_deg = std::floor(reach_deg * 10.0) / 10.0;
  }
  return c;
}

IdentifiedLinkage identified_linkage(const Calibration& before, double command_gain,
                                     double level_offset_rad, double configured_limit_rad) {
  IdentifiedLinkage out;
  out.command_gain = command_gain;
  out.level_offset_rad = level_offset_rad;
  out.before = before;
  out.corrected = std::abs(command_gain - 1.0) > kLinkageTolerance ||
                  std::abs(level_offset_rad * kDegPerRad) > kLevelToleranceDeg;
  out.after = out.corrected ? with_identified_linkage(before, command_gain, level_offset_rad,
                                                      configured_limit_rad)
                            : before;
  return out;
}

nlohmann::json linkage_to_json(const IdentifiedLinkage& linkage) {
  return {{"command_gain", linkage.command_gain},
          {"level_offset_deg", linkage.level_offset_rad * kDegPerRad},
          {"corrected", linkage.corrected},
          {"before",
           {{"deg_per_beam_deg", linkage.before.servo_deg_per_beam_deg},
            {"level_deg", linkage.before.servo_level_deg}}},
          {"after",
           {{"deg_per_beam_deg", linkage.after.servo_deg_per_beam_deg},
            {"level_deg", linkage.after.servo_level_deg},
            {"beam_limit_deg", linkage.after.beam_limit_deg}}}};
}

std::string linkage_found_text(const IdentifiedLinkage& linkage) {
  return "the beam turned " + fixed(linkage.command_gain, 3) + " of each commanded degree, " +
         fixed(linkage.level_offset_rad * kDegPerRad, 2) + " deg off level at 0";
}

std::string linkage_change_text(const IdentifiedLinkage& linkage) {
  const Calibration& before = linkage.before;
  const Calibration& after = linkage.after;
  return fixed(before.servo_deg_per_beam_deg, 2) + " -> " + fixed(after.servo_deg_per_beam_deg, 2) +
         " servo degrees per beam degree, level " + fixed(before.servo_level_deg, 1) + " -> " +
         fixed(after.servo_level_deg, 1) + " deg" +
         (after.beam_limit_deg > 0.0
              ? ", angle limit " + fixed(after.beam_limit_deg, 1) + " deg (what it reaches)"
              : std::string());
}

std::optional<std::string> validate(const Calibration& calibration, double beam_length_m,
                                    double configured_limit_rad) {
  const Calibration& c = calibration;
  if (c.point_count < 2 || c.point_count > Calibration::kMaxPoints) {
    return "adc_points: between 2 and " + std::to_string(Calibration::kMaxPoints) +
           " points, got " + std::to_string(c.point_count);
  }
  const double margin_m = 0.25 * beam_length_m;
  const double rising = c.points[1].position_m - c.points[0].position_m;
  for (std::size_t k = 0; k < c.point_count; ++k) {
    const AdcPoint& p = c.points[k];
    const std::string at = "adc_points[" + std::to_string(k) + "]";
    if (!(p.adc >= 0.0 && p.adc <= kAdcMax)) {
      return at + ".adc: " + shortest(p.adc) + " is outside 0–1023";
    }
    if (!(p.position_m >= -margin_m && p.position_m <= beam_length_m + margin_m)) {
      return at + ".position_cm: " + shortest(p.position_m * kCmPerM) + " is outside " +
             shortest(-margin_m * kCmPerM) + "–" + shortest((beam_length_m + margin_m) * kCmPerM);
    }
    if (k > 0) {
      const AdcPoint& q = c.points[k - 1];
      if (!(p.adc > q.adc)) {
        return at + ".adc: readings must increase from point to point";
      }
      const double step = p.position_m - q.position_m;
      if (step == 0.0 || (step > 0.0) != (rising > 0.0)) {
        return at + ".position_cm: positions must rise (or fall) throughout";
      }
    }
  }
  if (!(c.servo_deg_per_beam_deg >= 0.1 && c.servo_deg_per_beam_deg <= 10.0)) {
    return "servo.deg_per_beam_deg: " + shortest(c.servo_deg_per_beam_deg) + " is outside 0.1–10";
  }
  if (c.sign != 1 && c.sign != -1) {
    return "servo.sign: must be 1 or -1";
  }
  if (c.beam_limit_deg != 0.0 && !(c.beam_limit_deg >= 1.0 && c.beam_limit_deg <= 45.0)) {
    return "servo.beam_limit_deg: " + shortest(c.beam_limit_deg) + " is outside 1–45 (or 0: none)";
  }
  const double limit_rad = effective_angle_limit_rad(c, configured_limit_rad);
  const double reach_deg = c.servo_deg_per_beam_deg * limit_rad * kDegPerRad;
  // A micro-degree of slack: a limit computed as exactly what the servo reaches must pass.
  if (!(c.servo_level_deg - reach_deg >= -1e-6 &&
        c.servo_level_deg + reach_deg <= kServoMaxDeg + 1e-6)) {
    return "servo.level_deg: " + shortest(c.servo_level_deg) + " ± " + shortest(reach_deg) +
           " (the beam's angle limit through the linkage) leaves the servo's 0–180°; it reaches ±" +
           fixed(reachable_beam_deg(c), 1) + "° of beam tilt (servo.beam_limit_deg)";
  }
  if (!(c.pulse_min_us >= 400.0 && c.pulse_min_us < c.pulse_max_us && c.pulse_max_us <= 2600.0)) {
    return "servo.pulse_min_us/pulse_max_us: need 400 ≤ min < max ≤ 2600, got " +
           shortest(c.pulse_min_us) + "–" + shortest(c.pulse_max_us);
  }
  return std::nullopt;
}

json calibration_to_json(const Calibration& c) {
  json points = json::array();
  for (std::size_t k = 0; k < c.point_count; ++k) {
    points.push_back({{"adc", c.points[k].adc}, {"position_cm", c.points[k].position_m * kCmPerM}});
  }
  json out{{"adc_points", points},
           {"servo",
            {{"level_deg", c.servo_level_deg},
             {"deg_per_beam_deg", c.servo_deg_per_beam_deg},
             {"sign", c.sign},
             {"pulse_min_us", c.pulse_min_us},
             {"pulse_max_us", c.pulse_max_us}}}};
  if (c.beam_limit_deg > 0.0) {
    out["servo"]["beam_limit_deg"] = c.beam_limit_deg;
  }
  return out;
}

Calibration calibration_from_json(const json& document, double beam_length_m,
                                  double angle_limit_rad) {
  if (!document.is_object()) {
    throw std::invalid_argument("the calibration must be a JSON object");
  }
  for (const auto& [key, value] : document.items()) {
    if (key != "adc_points" && key != "servo") {
      throw std::invalid_argument("unknown member '" + key + "' (expected adc_points, servo)");
    }
  }
  Calibration c = default_calibration(beam_length_m);
  if (const auto it = document.find("adc_points"); it != document.end()) {
    if (!it->is_array()) {
      throw std::invalid_argument("adc_points must be an array of {adc, position_cm}");
    }
    if (it->size() < 2 || it->size() > Calibration::kMaxPoints) {
      throw std::invalid_argument("adc_points: between 2 and " +
                                  std::to_string(Calibration::kMaxPoints) + " points, got " +
                                  std::to_string(it->size()));
    }
    c.point_count = it->size();
    for (std::size_t k = 0; k < it->size(); ++k) {
      const json& p = (*it)[k];
      const std::string path = "adc_points[" + std::to_string(k) + "].";
      if (!p.is_object()) {
        throw std::invalid_argument(path.substr(0, path.size() - 1) + " must be an object");
      }
      c.points[k].adc = member_number(p, path.c_str(), "adc");
      c.points[k].position_m = member_number(p, path.c_str(), "position_cm") / kCmPerM;
    }
  }
  if (const auto it = document.find("servo"); it != document.end()) {
    if (!it->is_object()) {
      throw std::invalid_argument("servo must be an object");
    }
    for (const auto& [key, value] : it->items()) {
      if (key == "level_deg") {
        c.servo_level_deg = member_number(*it, "servo.", "level_deg");
      } else if (key == "deg_per_beam_deg") {
        c.servo_deg_per_beam_deg = member_number(*it, "servo.", "deg_per_beam_deg");
      } else if (key == "sign") {
        const double sign = member_number(*it, "servo.", "sign");
        c.sign = sign == 1.0 ? 1 : sign == -1.0 ? -1 : 0;
      } else if (key == "pulse_min_us") {
        c.pulse_min_us = member_number(*it, "servo.", "pulse_min_us");
      } else if (key == "pulse_max_us") {
        c.pulse_max_us = member_number(*it, "servo.", "pulse_max_us");
      } else if (key == "beam_limit_deg") {
        c.beam_limit_deg = member_number(*it, "servo.", "beam_limit_deg");
      } else {
        throw std::invalid_argument("servo: unknown member '" + key +
                                    "' (expected level_deg, deg_per_beam_deg, sign, "
                                    "pulse_min_us, pulse_max_us, beam_limit_deg)");
      }
    }
  }
  if (auto error = validate(c, beam_length_m, angle_limit_rad)) {
    throw std::invalid_argument(*error);
  }
  return c;
}

std::optional<Calibration> load_calibration(const std::filesystem::path& file, double beam_length_m,
                                            double angle_limit_rad) {
  std::ifstream in(file);
  if (!in) {
    return std::nullopt;
  }
  try {
    return calibration_from_json(json::parse(in), beam_length_m, angle_limit_rad);
  } catch (const std::exception& e) {
    throw std::runtime_error(file.string() + ": " + e.what());
  }
}

}  // namespace qbeam::daemon
