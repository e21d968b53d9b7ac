#include "commands/experiment.hpp"

#include <charconv>
#include <cmath>
#include <fstream>
#include <iostream>
#include <sstream>

#include "commands/experiment_report.hpp"
#include "common/atomic_file.hpp"
#include "common/text_format.hpp"
#include "config/serve_config.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/experiment.hpp"
#include "qbeam/core/robustness.hpp"
#include "qbeam/core/simulated_rig.hpp"
#include "qbeam/core/units.hpp"
#include "report/figures.hpp"

namespace qbeam::daemon {
namespace {

UsageError profile_error(const std::string& path, int line_number, const std::string& what) {
  std::string message = "--profile: ";
  message += path;
  message += " line ";
  message += std::to_string(line_number);
  message += ": ";
  message += what;
  return UsageError{message};
}

/// Rows of (t_s, angle_deg) from a profile CSV: an optional header line, then two numbers a line
/// with times increasing.
std::vector<std::array<double, 2>> read_profile(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    throw UsageError{"--profile: cannot open '" + path + "'"};
  }
  std::vector<std::array<double, 2>> rows;
  for_each_line(in, [&](int line_number, const std::string& line) {
    if (line.empty() || (line_number == 1 && line == "t_s,angle_deg")) {
      return;
    }
    const auto comma = line.find(',');
    const auto t = comma == std::string::npos
                       ? std::nullopt
                       : parse_number(std::string_view(line).substr(0, comma));
    const auto angle = comma == std::string::npos
                           ? std::nullopt
                           : parse_number(std::string_view(line).substr(comma + 1));
    if (!t || !angle) {
      throw profile_error(path, line_number, "expected t_s,angle_deg numbers, got '" + line + "'");
    }
    if (!rows.empty() && *t <= rows.back()[0]) {
      throw profile_error(path, line_number, "times must increase");
    }
    rows.push_back({*t, *angle});
  });
  if (rows.empty()) {
    throw UsageError{"--profile: " + path + " has no rows"};
  }
  return rows;
}

}  // namespace

ExperimentConfig build_config(const std::string& preset, std::optional<std::int64_t> seed,
                              const std::vector<std::string>& assignments) {
  ExperimentConfig config;
  if (auto error = apply_preset(config, preset)) {
    throw UsageError{"--preset: " + *error};
  }
  if (seed) {
    if (*seed < 0) {
      throw UsageError{"--seed: " + std::to_string(*seed) + " is negative"};
    }
    config.run.seed = *seed;
  }
  if (auto error = experiment_params().apply(config, assignments)) {
    throw UsageError{"--set " + *error};
  }
  fit_actions_to_plant(config);
  if (auto error = validate(config)) {
    throw UsageError{*error};
  }
  return config;
}

int run_experiment_command(const ExperimentOptions& options, std::ostream& out) {
  const ExperimentConfig config = build_config(options.preset, options.seed, options.assignments);
  std::string extra_css;
  if (!options.figure_style.empty()) {
    // Read before the run: a missing file fails at once, not after minutes of learning.
    std::error_code ec;
    const std::string css = read_text_file(options.figure_style);
    if (!std::filesystem::is_regular_file(options.figure_style, ec)) {
      throw UsageError{"--figure-style: cannot read '" + options.figure_style + "'"};
    }
    if (css.find("</style") != std::string::npos) {
      throw UsageError{"--figure-style: " + options.figure_style +
                       " holds '</style': give CSS rules only"};
    }
    extra_css = "/* " + options.figure_style + " */\n" + css + "\n";
  }
  const ExperimentResult result = run_experiment(config);
  if (!options.out_dir.empty()) {
    write_outputs(result, options.out_dir);
    write_figures(result, options.preset, options.out_dir, extra_css);
  }
  std::vector<RobustnessRow> robustness;
  if (options.robustness) {
    std::vector<RobustnessRun> runs;
    // Refining the network on each of the 96 rigs takes minutes: say how far it is.
    const bool slow = refines_on_each_rig(result);
    robustness = robustness_table(result, &runs, [&](int done, int points) {
      if (slow && (done % 12 == 0 || done == points)) {
        std::cerr << "robustness: " << done << " of " << points << " rigs\n";
      }
    });
    if (!options.out_dir.empty()) {
      write_robustness(robustness, runs, options.out_dir);
    }
  }
  if (options.json) {
    nlohmann::json j = api::experiment_to_json(result);
    if (options.robustness) {
      j["robustness"] = nlohmann::json::array();
      for (const auto& row : robustness) {
        j["robustness"].push_back({{"controller", row.controller},
                                   {"settled", row.settled},
                                   {"points", row.points},
                                   {"median_itae_cm_s2", row.median_itae_cm_s2}});
      }
    }
    out << j.dump(2) << "\n";
  } else {
    print_report(result, options.preset, out);
    if (options.robustness) {
      print_robustness(robustness, out);
    }
    if (!options.out_dir.empty()) {
      out << "\nWrote fig5_trials, fig6_q, fig7_policy, fig8_network and fig9_response (.svg "
             "and .csv) and result.json to "
          << options.out_dir << "\n";
    }
  }
  return 0;
}

int run_simulate_command(const SimulateOptions& options, std::ostream& out) {
  std::vector<std::string> assignments;
  if (options.ideal) {
    assignments = {"plant.viscous_friction_per_s=0",
                   "plant.coulomb_friction_cm_s2=0",
                   "plant.breakaway_friction_cm_s2=0",
                   "plant.servo_time_constant_s=0",
                   "plant.servo_rate_limit_deg_s=100000",
                   "sensor.noise_cm=0",
                   "sensor.adc_bits=0"};
  }
  assignments.insert(assignments.end(), options.assignments.begin(), options.assignments.end());
  const ExperimentConfig config = build_config("paper", options.seed, assignments);
  const double length_cm = config.plant.beam_length_m * kCmPerM;
  if (!(options.x0_cm >= 0.0 && options.x0_cm <= length_cm)) {
    throw UsageError{"--x0-cm: " + shortest(options.x0_cm) + " is outside [0, " +
                     shortest(length_cm) + "] cm"};
  }
  const double limit_deg = config.plant.angle_limit_rad * kDegPerRad;
  if (!(std::abs(options.angle_deg) <= limit_deg)) {
    throw UsageError{"--angle-deg: " + shortest(options.angle_deg) + " is beyond the +/-" +
                     shortest(limit_deg) + " deg limit"};
  }
  if (!(options.seconds > 0.0 && options.seconds <= 1e5)) {
    throw UsageError{"--seconds: " + shortest(options.seconds) + " is outside (0, 100000]"};
  }
  if (!(options.dt_s >= 1e-4 && options.dt_s <= options.seconds)) {
    throw UsageError{"--dt-s: " + shortest(options.dt_s) + " is outside [0.0001, seconds]"};
  }
  std::vector<std::array<double, 2>> profile;
  if (!options.profile.empty()) {
    profile = read_profile(options.profile);
  }

  SimulatedRig rig(config.plant, config.sensor, static_cast<std::uint64_t>(config.run.seed));
  const auto angle_at = [&](double t) {
    if (profile.empty()) {
      return options.angle_deg;
    }
    double angle = profile.front()[0] <= t ? profile.front()[1] : 0.0;
    for (const auto& row : profile) {
      if (row[0] <= t) {
        angle = row[1];
      }
    }
    return angle;
  };
  // The beam is held at the first commanded angle when the ball is let go.
  rig.place_ball(options.x0_cm / kCmPerM, angle_at(0.0) / kDegPerRad);
  out << "t_s,position_cm,velocity_cm_s,angle_deg\n";
  const auto samples = static_cast<long>(std::floor(options.seconds / options.dt_s + 1e-9));
  for (long i = 0; i <= samples; ++i) {
    const double t = static_cast<double>(i) * options.dt_s;
    const auto& s = rig.model().state();
    out << shortest(t) << ',' << shortest(s.position_m * kCmPerM) << ','
        << shortest(s.velocity_m_s * kCmPerM) << ',' << shortest(s.angle_rad * kDegPerRad) << '\n';
    if (i < samples) {
      rig.advance(options.dt_s, angle_at(t) / kDegPerRad);
    }
  }
  return 0;
}

}  // namespace qbeam::daemon
