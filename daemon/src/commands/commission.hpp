#pragma once
/// @file `qbeamd commission --serial DEVICE`: from a calibrated rig to a learned controller
/// holding its ball, with nobody touching it. Four steps, each reported with its figures:
///  1. identify: the ball brought to rest mid-beam, an excitation recorded and fitted; a record
///     that fits poorly is refused and taken again;
///  2. learn: the serve configuration on the rig's profile, learned offline until a learned
///     controller passes the gate on that profile (the paper preset, then the fine one);
///  3. deploy: the rig's daemon (`qbeamd serve` on the port, its own state directory) started,
///     the table and the network put in through its API and tested by its gate;
///  4. verify: on the rig itself, the LQR carries the ball near each end and the learned
///     controller brings it into the goal state, then holds it there for `hold_s`.
/// On success the rig's state directory holds the commissioned preset and profile
/// (commissioning/serve.json, which `qbeamd serve --plant firmata` then uses) and what was
/// learned. Any step that fails ends it with the beam level and says which and why; nothing of
/// the earlier commissioning is replaced then.

#include <cstdint>
#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

namespace qbeam::daemon {

struct CommissionOptions {
  std::string serial;
  std::string config_file;
  std::optional<std::string> state_dir;
  std::vector<std::string> assignments;  ///< key=value, as serve takes them
  std::optional<std::int64_t> seed;
  double duration_s = 60.0;  ///< each identification record
  int attempts = 3;          ///< identification records at most
  std::string preset;        ///< empty: paper, then fine if paper's controllers fail the gate
  double hold_s = 60.0;      ///< the last verification: the ball held in the goal state
};

/// 0 when the rig is commissioned; 1 when a step failed (named); 2 for bad options.
int run_commission_command(const CommissionOptions& options, std::ostream& out);

}  // namespace qbeam::daemon
