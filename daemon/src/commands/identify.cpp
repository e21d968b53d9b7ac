#include "commands/identify.hpp"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>

#include "commands/experiment.hpp"
#include "commands/rig_excitation.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/text_format.hpp"
#include "config/serve_config.hpp"
#include "qbeam/core/identification.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;

/// A record as CSV: the header t_s,command_deg,position_cm, then one row per period, evenly
/// spaced in time.
IdentRecord read_record(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    throw UsageError{"--record: cannot open '" + path + "'"};
  }
  auto fail = [&](int line, const std::string& what) {
    return UsageError{"--record: " + path + " line " + std::to_string(line) + ": " + what};
  };
  IdentRecord record;
  std::vector<double> times;
  for_each_line(in, [&](int line_number, const std::string& line) {
    if (line_number == 1) {
      if (line != "t_s,command_deg,position_cm") {
        throw fail(1, "expected the header t_s,command_deg,position_cm, got '" + line + "'");
      }
      return;
    }
    if (line.empty()) {
      return;
    }
    const auto a = line.find(',');
    const auto b = a == std::string::npos ? a : line.find(',', a + 1);
    const auto t = a == std::string::npos ? std::nullopt : parse_number(line.substr(0, a));
    const auto u =
        b == std::string::npos ? std::nullopt : parse_number(line.substr(a + 1, b - a - 1));
    const auto x = b == std::string::npos ? std::nullopt : parse_number(line.substr(b + 1));
    if (!t || !u || !x) {
      throw fail(line_number, "expected three numbers, got '" + line + "'");
    }
    if (times.size() >= 2) {
      const double period = times[1] - times[0];
      if (std::abs((*t - times.back()) - period) > 0.01 * period) {
        throw fail(line_number, "rows must be evenly spaced (" + shortest(period) +
                                    " s apart, as the first two)");
      }
    } else if (!times.empty() && !(*t > times.back())) {
      throw fail(line_number, "times must increase");
    }
    times.push_back(*t);
    record.command_rad.push_back(*u * kRadPerDeg);
    record.position_m.push_back(*x * kMPerCm);
  });
  if (times.size() < 2) {
    throw UsageError{"--record: " + path + " has fewer than two rows"};
  }
  record.period_s = times[1] - times[0];
  return record;
}

void print_report(const json& doc, const std::string& out_dir, std::ostream& out) {
  const auto periods = doc.at("periods").get<std::size_t>();
  const double period_s = doc.at("period_s").get<double>();
  const auto split = doc.at("validation_start").get<std::size_t>();
  out << "Identification: " << periods << " periods of " << shortest(period_s) << " s ("
      << fixed(static_cast<double>(periods) * period_s, 1) << " s), fitted on the first "
      << fixed(static_cast<double>(split) * period_s, 1) << " s, validated on the rest\n\n"
      << "| parameter | fitted | ± 1 sigma | from | truth |\n|---|---|---|---|---|\n";
  for (const auto& p : doc.at("parameters")) {
    const bool excited = p.at("excited").get<bool>();
    const auto unit = p.at("unit").get<std::string>();
    out << "| " << p.at("key").get<std::string>() << (unit.empty() ? "" : " (" + unit + ")")
        << " | " << fixed(p.at("value").get<double>(), 4) << " | "
        << (excited ? fixed(p.at("sigma").get<double>(), 4) : std::string("not excited")) << " | "
        << (p.at("initial").is_null() ? std::string("-") : fixed(p.at("initial").get<double>(), 4))
        << " | "
        << (p.at("truth").is_null() ? std::string("-") : fixed(p.at("truth").get<double>(), 4))
        << " |\n";
  }
  out << "\nresidual: fit " << fixed(doc.at("fit_rms_cm").get<double>(), 3) << " cm, validation "
      << fixed(doc.at("validation_rms_cm").get<double>(), 3)
      << " cm (the initial parameters: " << fixed(doc.at("initial_rms_cm").get<double>(), 3)
      << " cm)\n";
  const json& profile = doc.at("profile");
  for (const auto& p : doc.at("parameters")) {
    if (p.at("key") == "plant.breakaway_friction_cm_s2" && !p.at("excited").get<bool>() &&
        profile.contains("plant.breakaway_friction_cm_s2")) {
      out << "the breakaway friction was not excited (the ball did not come to rest): the "
             "profile takes the rolling friction's "
          << fixed(profile.at("plant.breakaway_friction_cm_s2").get<double>(), 2)
          << " cm/s^2, the least the model allows, not the default\n";
    }
    if (p.at("key") == "level_offset_deg" && std::abs(p.at("value").get<double>()) > 0.5 &&
        !doc.contains("linkage")) {
      out << "the beam is " << fixed(p.at("value").get<double>(), 2)
          << " deg off level at a commanded 0: calibrate the level again (qbeamd calibrate)\n";
    }
  }
  if (!out_dir.empty()) {
    const std::string profile_path = (std::filesystem::path(out_dir) / "profile.json").string();
    out << "profile: " << profile_path << " (qbeamd experiment --plant-profile " << profile_path
        << ")\n";
  }
}

/// How the rig's periods kept time: a record whose periods started late is a record of another
/// period than the fit assumes.
void report_rig_record(const RigRecord& rig, std::ostream& out) {
  const auto periods = rig.record.position_m.size();
  out << "the ball rested at the middle after " << fixed(rig.centring_s, 1) << " s"
      << (rig.centring_boost > 1.0
              ? " (the LQR's angle scaled " + fixed(rig.centring_boost, 2) +
                    " times: the ball stayed put, so the beam turns less than commanded)"
              : std::string())
      << "; recorded " << periods << " periods from " << rig.board << ", reports every "
      << shortest(rig.sampling_interval_s * 1000.0) << " ms; "
      << (rig.realtime ? "SCHED_FIFO" : "not real-time (no privilege for SCHED_FIFO)") << ", "
      << rig.late_periods << " periods started over a tenth of a period late (worst "
      << fixed(rig.worst_late_s * 1000.0, 2) << " ms)\n";
  if (const char* why =
          uneven_record(rig.late_periods, rig.worst_late_s, periods, rig.record.period_s)) {
    out << "warning: " << why
        << "; the fit assumes even periods, so its lag and friction may be off (take the record "
           "again; run it where the thread gets SCHED_FIFO)\n";
  }
}

}  // namespace

ServeOptions rig_serve_options(const IdentifyCommandOptions& options) {
  ServeOptions serve;
  serve.config_file = options.config_file;
  serve.state_dir = options.state_dir;
  serve.plant = "firmata";
  serve.serial = options.serial;
  serve.http = "off";
  serve.assignments.emplace_back("rig.sampling_interval_ms=2");
  serve.assignments.insert(serve.assignments.end(), options.assignments.begin(),
                           options.assignments.end());
  return serve;
}

ServeConfig serve_config_for_rig(const IdentifyCommandOptions& options) {
  ServeConfig config = build_serve_config(rig_serve_options(options));
  if (options.seed) {
    config.experiment.run.seed = *options.seed;
  }
  return config;
}

RigIdentification identify_rig(const ServeConfig& rig_config, const ExcitationParams& excitation,
                               std::ostream& progress) {
  RigIdentification out;
  out.rig = record_excitation_on_rig(rig_config, excitation, rig_config.rig.banner_timeout_s + 10.0,
                                     progress);
  report_rig_record(out.rig, progress);
  IdentifyOptions fit;
  fit.initial_delay_s = rig_config.experiment.sensor.delay_s;
  fit.fit_gain = true;  // the linkage ratio, from the ball's acceleration under the steps
  try {
    out.result = identify(out.rig.record, rig_config.experiment.plant, fit);
  } catch (const std::invalid_argument& e) {
    throw UsageError{std::string("identify: ") + e.what() + " (nothing saved)"};
  }
  const double configured_rad = rig_config.experiment.plant.angle_limit_rad;
  out.linkage = identified_linkage(out.rig.calibration, out.result.command_gain,
                                   out.result.level_offset_rad, configured_rad);
  const double length_m = rig_config.experiment.plant.beam_length_m;
  if (const auto error = validate(out.linkage.after, length_m, configured_rad)) {
    throw SerialError{"identify: the linkage the fit found (" + linkage_found_text(out.linkage) +
                      ") is not one the servo can drive: " + *error + "; nothing saved"};
  }
  // The profile's angle limit is the corrected calibration's: what the rig's daemon will hold.
  out.doc = identification_json(out.rig.record, out.result, std::nullopt, 0.0,
                                effective_angle_limit_rad(out.linkage.after, configured_rad));
  out.doc["linkage"] = linkage_to_json(out.linkage);
  out.poor = poor_fit(out.doc, out.rig.end_stop_readings);
  return out;
}

void save_corrected_linkage(const RigIdentification& id, const ServeConfig& rig_config,
                            const std::optional<std::filesystem::path>& keep_as,
                            std::ostream& out) {
  const Calibration& before = id.linkage.before;
  if (!id.linkage.corrected) {
    out << "  linkage: the calibration's " << fixed(before.servo_deg_per_beam_deg, 2)
        << " servo degrees per beam degree and level at " << fixed(before.servo_level_deg, 1)
        << " deg agree with the rig's (" << linkage_found_text(id.linkage) << ")\n";
    return;
  }
  const std::filesystem::path file =
      std::filesystem::path(rig_config.state_dir) / "calibration.json";
  if (keep_as) {
    std::error_code ec;
    std::filesystem::create_directories(keep_as->parent_path(), ec);
    write_file_atomically(*keep_as, calibration_to_json(before).dump(2) + "\n");
  }
  write_file_atomically(file, calibration_to_json(id.linkage.after).dump(2) + "\n");
  out << "  linkage corrected (" << linkage_found_text(id.linkage)
      << "): " << linkage_change_text(id.linkage)
      << (id.rig.saved_calibration ? "" : "; there was no calibration.json: the default's") << "; "
      << file.string() << " saved"
      << (keep_as ? ", the one before as " + keep_as->string() : std::string()) << "\n"
      << std::flush;
}

int run_identify_command(const IdentifyCommandOptions& options, std::ostream& out) {
  if (!options.serial.empty() && !options.record.empty()) {
    throw UsageError{"--serial and --record: the record comes from one of them, not both"};
  }
  // With --serial the assignments are the daemon's (rig.* keys too), and the model the fit
  // starts from is the one serve would run.
  const std::optional<ServeConfig> rig_config =
      options.serial.empty() ? std::nullopt : std::optional(serve_config_for_rig(options));
  const ExperimentConfig config = rig_config
                                      ? rig_config->experiment
                                      : build_config("paper", options.seed, options.assignments);
  if (!(options.duration_s >= kShortestRecordS && options.duration_s <= kLongestRecordS)) {
    throw UsageError{
        "--duration-s: " + shortest(options.duration_s) + " is outside [" +
        shortest(kShortestRecordS) + ", " + shortest(kLongestRecordS) +
        "] s (the fit needs eight 1 s pieces and a quarter of the record to validate)"};
  }
  if (!(options.period_s >= 0.005 && options.period_s <= 0.5)) {
    throw UsageError{"--period-s: " + shortest(options.period_s) + " is outside [0.005, 0.5] s"};
  }
  if (!(std::abs(options.level_offset_deg) <= 5.0)) {
    throw UsageError{"--level-offset-deg: " + shortest(options.level_offset_deg) +
                     " is beyond +/-5 deg"};
  }
  std::string out_dir = options.out_dir;
  // The files in out_dir (when there is one), then the report or the document.
  const auto save_and_report = [&](const IdentRecord& record, const IdentificationResult& result,
                                   const json& doc) {
    if (!out_dir.empty()) {
      try {
        write_identification(out_dir, record, result, doc);
      } catch (const UsageError& e) {
        throw UsageError{std::string("--out: ") + e.what()};
      }
    }
    if (options.json) {
      out << doc.dump(2) << '\n';
    } else {
      print_report(doc, out_dir, out);
    }
  };
  ExcitationParams excitation;
  excitation.duration_s = options.duration_s;
  excitation.period_s = options.period_s;
  excitation.seed = static_cast<std::uint64_t>(config.run.seed);
  if (rig_config) {
    if (out_dir.empty()) {
      out_dir = (std::filesystem::path(rig_config->state_dir) / "identification").string();
    }
    std::ostream& progress = options.json ? std::cerr : out;
    const RigIdentification rig = identify_rig(*rig_config, excitation, progress);
    if (!rig.poor.empty()) {
      // A poor record never becomes a profile: the person sees the table and why.
      print_report(rig.doc, "", progress);
      throw SerialError{"identify: not saved: " + rig.poor +
                        "; take the record again with the ball on the beam and free to roll"};
    }
    save_and_report(rig.rig.record, rig.result, rig.doc);
    save_corrected_linkage(rig, *rig_config,
                           std::filesystem::path(out_dir) / "calibration.before.json", progress);
    return 0;
  }
  // The fit starts from the declared defaults; what it does not fit (length, limits, the
  // integration step) is the configured model's.
  BallBeamParams initial = declared_fit_start(config.plant);
  IdentRecord record;
  std::optional<ExperimentConfig> truth;
  if (options.record.empty()) {
    record = record_excitation(excitation, config.plant, config.sensor,
                               options.level_offset_deg * kRadPerDeg,
                               static_cast<std::uint64_t>(config.run.seed));
    truth = config;
  } else {
    record = read_record(options.record);
    initial = config.plant;
  }
  IdentifyOptions fit;
  if (!truth) {
    fit.initial_delay_s = config.sensor.delay_s;
  }
  IdentificationResult result;
  try {
    result = identify(record, initial, fit);
  } catch (const std::invalid_argument& e) {
    throw UsageError{std::string(options.record.empty() ? "identify: " : "--record: ") + e.what()};
  }
  save_and_report(record, result,
                  identification_json(record, result, truth, options.level_offset_deg));
  return 0;
}

}  // namespace qbeam::daemon
