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
  /// The rig finds the rail's ends and the servo's direction itself: the beam tilts the ball
  /// onto each end stop in turn (steps 1, 2 and the direction of 4 without a person).
  bool by_tilt = false;
  /// The level and the linkage ratio are kept as saved (or the defaults, 90 degrees and 1:1),
  /// not asked: with by_tilt, no question at all.
  bool keep_linkage = false;
};

/// Prompts on `out`, answers from `in`. Throws UsageError or SerialError; saves nothing unless
/// every step succeeded.
int run_calibrate_command(const CalibrateOptions& options, std::istream& in, std::ostream& out);

}  // namespace qbeam::daemon
