#pragma once
/// @file The rig.* keys: the serial link, the board's pins and the faults' thresholds.

#include "qbeam/core/params.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {

// clang-format off
#define QBEAM_RIG_PARAMS(X) \
  X(int, baud, "baud", "", 1.0, 57600.0, 9600.0, 2000000.0, \
    "Serial speed; StandardFirmata runs at 57600.") \
  X(int, analog_channel, "analog_channel", "", 1.0, 0.0, 0.0, 15.0, \
    "Analog input of the ball-position rail (0 = A0).") \
  X(int, servo_pin, "servo_pin", "", 1.0, 9.0, 2.0, 127.0, \
    "Digital pin of the beam servo (9 = D9).") \
  X(double, sampling_interval_s, "sampling_interval_ms", "ms", 1e-3, 10.0, 1.0, 1000.0, \
    "Firmata's analog reporting interval (StandardFirmata 2.4 never goes below 10 ms, 2.5 below 1 ms).") \
  X(double, banner_timeout_s, "banner_timeout_s", "s", 1.0, 5.0, 0.0, 60.0, \
    "How long to wait for the board's banner after opening the port (it resets on open) before querying it.") \
  X(double, reply_timeout_s, "reply_timeout_s", "s", 1.0, 1.0, 0.05, 60.0, \
    "How long to wait for each handshake reply.") \
  X(int, sample_timeout_periods, "sample_timeout_periods", "", 1.0, 3.0, 1.0, 10000.0, \
    "Fault when no analog report came for this many loop periods (at least 3 sampling intervals).") \
  X(double, stuck_s, "stuck_s", "s", 1.0, 5.0, 0.0, 3600.0, \
    "Fault when the reading stays exactly the same this long while the beam was tilted both ways; 0 = off.") \
  X(double, stuck_tilt_rad, "stuck_tilt_deg", "deg", 0.017453292519943295, 2.0, 0.1, 45.0, \
    "The tilt each way that must have moved the ball for the stuck-sensor check.") \
  X(double, range_margin_m, "range_margin_cm", "cm", 0.01, 2.0, 0.0, 100.0, \
    "Fault when the calibrated position leaves the beam by more than this.") \
  X(double, dropout_jump_m, "dropout_jump_cm", "cm", 0.01, 5.0, 0.0, 100.0, \
    "A reading this far from the last one taken is a wiper that lost contact (a ball moves about 1.4 cm in 10 ms at most): the last reading is kept instead, for up to rig.dropout_hold_s; 0 = off.") \
  X(double, dropout_hold_s, "dropout_hold_s", "s", 1.0, 0.05, 0.0, 10.0, \
    "How long a jump is taken for a lost contact; a reading that stays there longer is where the ball is (and the range and stuck checks judge it).") \
  X(double, reconnect_min_s, "reconnect_min_s", "s", 1.0, 0.5, 0.01, 3600.0, \
    "First wait before reopening the port after a failure; doubles each failure.") \
  X(double, reconnect_max_s, "reconnect_max_s", "s", 1.0, 10.0, 0.01, 3600.0, \
    "Longest wait between reconnection attempts.")
// clang-format on

struct RigParams {
  QBEAM_RIG_PARAMS(QBEAM_PARAM_MEMBER)
};

/// The rig.* keys.
const ParamTable<RigParams>& rig_params();

}  // namespace qbeam::daemon
