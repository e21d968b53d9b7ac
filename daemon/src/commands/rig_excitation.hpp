#pragma once
/// @file The excitation of `qbeamd identify --serial`, run on the rig itself: the Firmata plant
/// on its port, a SCHED_FIFO thread at the excitation's period (the LQR holding the ball near
/// the middle, steps added to its angle), the beam levelled at the end and on every way out.

#include <cstdint>
#include <iosfwd>
#include <string>

#include "config/serve_config.hpp"
#include "plant/firmata/calibration.hpp"
#include "qbeam/core/identification.hpp"
#include "report/identification_files.hpp"

namespace qbeam::daemon {

/// What the rig recorded, and how well the periods kept time.
struct RigRecord {
  IdentRecord record;
  std::string board;               ///< "StandardFirmata.ino 2.5 over libserialport"
  double sampling_interval_s = 0;  ///< the board's analog reporting interval
  bool realtime = false;           ///< the thread got SCHED_FIFO
  int late_periods = 0;            ///< started more than a tenth of a period late
  double worst_late_s = 0.0;
  bool saved_calibration = false;  ///< calibration.json was found in the state directory
  Calibration calibration;         ///< the one the record was taken with (saved, or default)
  double centring_s = 0.0;         ///< how long the LQR took to bring the ball to rest mid-beam
  double centring_boost = 1.0;     ///< how much it scaled its angle up to (Excitation::boost)
  /// The readings of the record that lay within kEndStopMarginM of an end: the ball touched a
  /// stop, whose contact the model does not have.
  int end_stop_readings = 0;
};

/// Connects to `config.serial` (within `connect_timeout_s`), brings the ball to rest at the
/// middle (ExcitationParams::centre_*), runs `params` on the rig and levels the beam. SIGINT or
/// SIGTERM ends it early, levelled. Throws SerialError when the rig does not come up, faults
/// (named) or does not bring the ball to rest at the middle, UsageError for a calibration that does
/// not load or a signal.
RigRecord record_excitation_on_rig(const ServeConfig& config, const ExcitationParams& params,
                                   double connect_timeout_s, std::ostream& out);

}  // namespace qbeam::daemon
