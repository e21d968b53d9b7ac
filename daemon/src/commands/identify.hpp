#pragma once
/// @file `qbeamd identify`: the plant model's parameters fitted to an excitation, recorded on
/// the simulated plant or read from a CSV, and written as a plant profile.

#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/identification.hpp"

namespace qbeam::daemon {

struct IdentifyCommandOptions {
  /// The model's parameters: the simulated rig's (its truth), or with --record the fit's start.
  std::vector<std::string> assignments;
  double level_offset_deg = 0.0;  ///< the simulated beam's angle at a commanded 0
  double duration_s = 60.0;
  double period_s = 0.02;
  std::optional<std::int64_t> seed;
  std::string record;       ///< CSV of t_s,command_deg,position_cm: fitted instead of a simulation
  std::string serial;       ///< the rig's port: the excitation runs there instead of a simulation
  std::string config_file;  ///< with serial: the daemon's (rig.* keys, state_dir)
  std::optional<std::string> state_dir;  ///< with serial: the calibration's; the profile's home
  std::string out_dir;  ///< profile.json, identification.json, .csv and .svg (with serial: by
                        ///< default the state directory's identification/)
  bool json = false;
};

int run_identify_command(const IdentifyCommandOptions& options, std::ostream& out);

/// The document identification.json holds (the API's result too): every parameter with its
/// sigma, start and, when the record came from a simulation, `truth` (its parameters);
/// the residuals; the profile.
nlohmann::json identification_json(const IdentRecord& record, const IdentificationResult& result,
                                   const std::optional<ExperimentConfig>& truth,
                                   double truth_offset_deg);
/// profile.json, identification.json, .csv (measured against simulated) and .svg in `dir`,
/// created if missing, each written atomically. Throws UsageError when `dir` cannot be made.
void write_identification(const std::filesystem::path& dir, const IdentRecord& record,
                          const IdentificationResult& result, const nlohmann::json& doc);
/// Why a rig's record is not one of even periods, as the fit assumes (a period started over two
/// periods late, or over 20 % of them late), or nullptr when it is.
const char* uneven_record(int late_periods, double worst_late_s, std::size_t periods,
                          double period_s);
/// Where a fit of a simulated record starts: the declared defaults of the fitted parameters,
/// the configured ones of the rest (length, gravity, limits, the integration step).
BallBeamParams declared_fit_start(const BallBeamParams& configured);

}  // namespace qbeam::daemon
