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

int run_identify_command(const IdentifyCommandOptions& options, std::ostream& out);

}  // namespace qbeam::daemon
