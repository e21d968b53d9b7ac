#include "report/identification_files.hpp"

#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/text_format.hpp"
#include "qbeam/core/units.hpp"
#include "report/figures.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;

constexpr const char* kRollingKey = "plant.coulomb_friction_cm_s2";
constexpr const char* kBreakawayKey = "plant.breakaway_friction_cm_s2";

/// The fitted keys as a plant profile: what --plant-profile and a serve config file read.
/// With a rig's record, also the rig's angle limit (its calibration's, when that is smaller than
/// the configured one): an experiment on the profile then learns the rig's action grid, which the
/// rig's daemon's PUT /q demands.
json profile_json(const IdentificationResult& result, std::optional<double> rig_angle_limit_rad) {
  json profile = json::object();
  std::optional<double> rolling;
  bool breakaway_excited = false;
  for (const auto& p : result.parameters) {
    if (p.excited && p.key.find('.') != std::string::npos) {
      profile[p.key] = std::round(p.value * 1e6) / 1e6;
    }
    if (p.key == kRollingKey) {
      rolling = p.value;
    }
    breakaway_excited = breakaway_excited || (p.key == kBreakawayKey && p.excited);
  }
  // A ball that never came to rest under the excitation says nothing of its breakaway friction.
  // Left out, the simulator would take its default (28 cm/s^2) on a rig that may have none: the
  // profile takes the least the model allows, the rolling friction, and the stiction that helps
  // a controller hold the ball is not assumed.
  if (!breakaway_excited && rolling) {
    profile[kBreakawayKey] = std::round(*rolling * 1e6) / 1e6;
  }
  if (rig_angle_limit_rad) {
    profile["plant.angle_limit_deg"] = std::round(*rig_angle_limit_rad * kDegPerRad * 1e6) / 1e6;
  }
  return profile;
}

void write_csv(const IdentRecord& record, const IdentificationResult& result,
               const std::filesystem::path& path) {
  std::ostringstream csv;
  csv << "t_s,command_deg,measured_cm,simulated_cm,part\n";
  for (std::size_t k = 0; k < record.position_m.size(); ++k) {
    csv << shortest(static_cast<double>(k) * record.period_s) << ','
        << shortest(record.command_rad[k] * kDegPerRad) << ','
        << shortest(record.position_m[k] * kCmPerM) << ','
        << (std::isfinite(result.simulated_m[k]) ? shortest(result.simulated_m[k] * kCmPerM)
                                                 : std::string())
        << ',' << (k < result.validation_start ? "fit" : "validation") << '\n';
  }
  write_file_atomically(path, csv.str());
}

}  // namespace

/// The document identification.json holds; `truth` is the simulated rig's, when it was one.
json identification_json(const IdentRecord& record, const IdentificationResult& result,
                         const std::optional<ExperimentConfig>& truth, double truth_offset_deg,
                         std::optional<double> rig_angle_limit_rad) {
  json parameters = json::array();
  for (const auto& p : result.parameters) {
    // The noise is not fitted from a start: it is what the fit leaves.
    const bool started = p.key != "sensor.noise_cm";
    json row{{"key", p.key},         {"unit", p.unit},
             {"value", p.value},     {"sigma", p.excited ? json(p.sigma) : json(nullptr)},
             {"excited", p.excited}, {"initial", started ? json(p.initial) : json(nullptr)},
             {"truth", nullptr}};
    if (truth) {
      if (p.key == "level_offset_deg") {
        row["truth"] = truth_offset_deg;
      } else if (const auto* param = experiment_params().find(p.key)) {
        row["truth"] = experiment_params().get_edge(*truth, *param);
      }
    }
    parameters.push_back(row);
  }
  return json{{"periods", record.position_m.size()},
              {"period_s", record.period_s},
              {"validation_start", result.validation_start},
              {"parameters", parameters},
              {"initial_rms_cm", result.initial_rms_m * kCmPerM},
              {"fit_rms_cm", result.fit_rms_m * kCmPerM},
              {"validation_rms_cm", result.validation_rms_m * kCmPerM},
              {"iterations", result.iterations},
              {"delay_statistic", result.delay_statistic},
              {"profile", profile_json(result, rig_angle_limit_rad)}};
}

void write_identification(const std::filesystem::path& dir, const IdentRecord& record,
                          const IdentificationResult& result, const json& doc) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    throw UsageError{"cannot create '" + dir.string() + "': " + ec.message()};
  }
  write_file_atomically(dir / "profile.json", doc.at("profile").dump(2) + "\n");
  write_file_atomically(dir / "identification.json", doc.dump(2) + "\n");
  write_csv(record, result, dir / "identification.csv");
  write_identification_figure(record, result, dir / "identification.svg");
}

const char* uneven_record(int late_periods, double worst_late_s, std::size_t periods,
                          double period_s) {
  // What spoils a fit (records of the fake board in CI and here): a stall of many periods, after
  // which the rig ran on with the last command and the periods it missed came back to back
  // (357 and 640 ms: noise 0.46 and 1.06 cm), not many slightly late periods (88, 352 and 353
  // late with the worst 12.4, 17.2 and 20.5 ms: every parameter within the test's bounds).
  if (worst_late_s > 2.0 * period_s) {
    return "a period started over two periods late";
  }
  if (static_cast<std::size_t>(late_periods) * 5 > periods) {
    return "over 20 % of the periods started late";
  }
  return nullptr;
}

std::string poor_fit(const nlohmann::json& doc, int end_stop_readings) {
  if (end_stop_readings > 0) {
    return std::to_string(end_stop_readings) + " readings of the record lay within " +
           fixed(kEndStopMarginM * kCmPerM, 0) + " cm of an end stop";
  }
  const double validation_cm = doc.at("validation_rms_cm").get<double>();
  if (!(validation_cm <= kWorstValidationRmsCm)) {
    return "the fitted model predicts the record's last quarter within " + fixed(validation_cm, 2) +
           " cm rms, over " + fixed(kWorstValidationRmsCm, 1) + " cm";
  }
  return {};
}

BallBeamParams declared_fit_start(const BallBeamParams& configured) {
  BallBeamParams initial;
  initial.beam_length_m = configured.beam_length_m;
  initial.gravity_m_s2 = configured.gravity_m_s2;
  initial.angle_limit_rad = configured.angle_limit_rad;
  initial.step_s = configured.step_s;
  return initial;
}

}  // namespace qbeam::daemon
