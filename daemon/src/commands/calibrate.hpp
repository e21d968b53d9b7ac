#pragma once
/// @file `qbeamd calibrate`: a person walks the rig through its calibration; saved as
/// calibration.json in the state directory.

#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

namespace qbeam::daemon {

struct CalibrateOptions {
  std::string serial;
  std::string config_file;
  std::optional<std::string> state_dir;
  std::vector<std::string> assignments;  ///< key=value (rig.* keys, plant.beam_length_cm, ...)
};

/// Prompts on `out`, answers from `in`. Throws UsageError or SerialError; saves nothing unless
/// every step succeeded.
int run_calibrate_command(const CalibrateOptions& options, std::istream& in, std::ostream& out);

}  // namespace qbeam::daemon
