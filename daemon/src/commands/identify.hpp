#pragma once
/// @file `qbeamd identify`: the plant model's parameters fitted to an excitation, recorded on
/// the simulated plant or read from a CSV, and written as a plant profile.

#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "commands/rig_excitation.hpp"
#include "config/serve_config.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/identification.hpp"
#include "report/identification_files.hpp"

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

/// serve's options for the rig from the same --config, --state-dir and --set, without HTTP;
/// reports every 2 ms unless they say otherwise (StandardFirmata 2.4 never goes below 10 ms), so
/// that a reading is at most that old when the period starts.
ServeOptions rig_serve_options(const IdentifyCommandOptions& options);
/// The rig's configuration as serve would build it from rig_serve_options, with --seed.
ServeConfig serve_config_for_rig(const IdentifyCommandOptions& options);

/// A rig's identification: what it recorded, the fit, identification.json's document, and why
/// the fit must not become a profile (empty when it may).
struct RigIdentification {
  RigRecord rig;
  IdentificationResult result;
  nlohmann::json doc;
  std::string poor;
  /// The linkage the fit found and the record's calibration corrected by it (the same as
  /// rig.calibration when within the tolerances); the profile's angle limit is what it reaches.
  IdentifiedLinkage linkage;
};

/// Saves `id.linkage.after` as the state directory's calibration.json when the fit corrected it,
/// the one before kept as `keep_as` when given; says what changed beside what the calibration
/// (the person's answer, or the default) had.
void save_corrected_linkage(const RigIdentification& id, const ServeConfig& rig_config,
                            const std::optional<std::filesystem::path>& keep_as, std::ostream& out);

/// Brings the ball to rest mid-beam, records `excitation` on the rig of `rig_config` (progress
/// on `progress`) and fits the model, starting from the configured one. Saves nothing.
RigIdentification identify_rig(const ServeConfig& rig_config, const ExcitationParams& excitation,
                               std::ostream& progress);

int run_identify_command(const IdentifyCommandOptions& options, std::ostream& out);

}  // namespace qbeam::daemon
