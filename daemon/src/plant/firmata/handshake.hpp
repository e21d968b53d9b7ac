#pragma once
/// @file Meeting a StandardFirmata board over an open port: banner or query, the capability and
/// analog-mapping replies, servo and reporting set up, the first report. Shared by the link
/// thread and `qbeamd calibrate`. Not real-time.

#include <atomic>
#include <functional>
#include <string>

#include "plant/firmata/calibration.hpp"
#include "plant/firmata/firmata.hpp"
#include "plant/firmata/rig_params.hpp"
#include "plant/firmata/serial_port.hpp"

namespace qbeam::daemon {

/// What the handshake learned about the board.
struct BoardInfo {
  int protocol_major = 0;
  int protocol_minor = 0;
  std::string firmware;  ///< e.g. "StandardFirmata.ino"
  int firmware_major = 0;
  int firmware_minor = 0;
  bool banner = false;  ///< it announced itself (reset on open) rather than being queried
  int analog_pin = -1;  ///< the digital pin number of the analog channel (A0 = 14 on an Uno)
  double sampling_interval_s = 0.0;  ///< what the firmware will actually use
  /// The largest reading the analog pin's converter can make (the Uno's 10 bits: 1023); a report
  /// above it is a corrupted message, not a reading.
  int analog_max = 16383;
};

/// Reads and decodes what `port` brings until `done(message)` returns true (then true),
/// `timeout_s` passes or `stop` is set (false). Not real-time. Throws SerialError when the port
/// fails.
bool read_messages(SerialPort& port, firmata::Decoder& decoder, double timeout_s,
                   const std::atomic<bool>& stop,
                   const std::function<bool(const firmata::Message&)>& done);

/// The handshake over an open port: banner or query, capability and analog-mapping queries (each
/// reply awaited: the Uno's 64-byte receive buffer has no flow control), servo and reporting set
/// up, the beam levelled, the first report awaited. Not real-time; gives up early when `stop`
/// becomes true. Throws SerialError naming the step that failed.
BoardInfo firmata_handshake(SerialPort& port, const RigParams& params,
                            const Calibration& calibration, const std::atomic<bool>& stop);

}  // namespace qbeam::daemon
