#pragma once
/// @file The serial link to the rig: libserialport for real USB/native ports, a plain termios
/// backend for what libserialport 0.1.1 refuses (pseudo-terminals, socat/ser2net bridges).

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "common/error.hpp"

namespace qbeam::daemon {

/// Opening or configuring a port failed; the message names the port and the reason.

enum class IoStatus : std::uint8_t {
  kOk,          ///< `bytes` moved (> 0)
  kWouldBlock,  ///< nothing to read, or no room to write
  kHangup,      ///< the other end is gone (cable pulled, pty closed)
  kError,       ///< any other failure; `error` holds errno
};

struct IoResult {
  IoStatus status = IoStatus::kOk;
  std::size_t bytes = 0;
  int error = 0;
};

/// An open, configured port (8N1, raw, no flow control, HUPCL cleared so that closing it does
/// not drop DTR and reset the board, exclusive). Both backends move bytes through the
/// descriptor: libserialport 0.1.1's sp_nonblocking_read reports a hang-up as "0 bytes", the
/// same as "no data", and the loop must tell them apart.
class SerialPort {
 public:
  SerialPort() = default;
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;
  SerialPort(SerialPort&&) = delete;
  SerialPort& operator=(SerialPort&&) = delete;
  virtual ~SerialPort();

  /// "libserialport" or "termios".
  [[nodiscard]] virtual std::string_view backend() const = 0;
  [[nodiscard]] const std::string& path() const { return path_; }
  /// Why libserialport was not used, when it was not (empty otherwise).
  [[nodiscard]] const std::string& fallback_reason() const { return fallback_reason_; }

  /// Reads what is there, never for more bytes. Not for the loop: a tty with nothing to read
  /// first waits for the kernel worker that hands received bytes on (tty_buffer_flush_work).
  IoResult read_some(std::span<std::uint8_t> buffer);
  /// Writes what fits, never waits. @note Real-time safe (one write(2)).
  IoResult write_some(std::span<const std::uint8_t> bytes);
  /// Writes all of `bytes` within `timeout_s`; false on timeout or error. Not real-time.
  bool write_all(std::span<const std::uint8_t> bytes, double timeout_s);
  /// Waits until a byte can be read or `timeout_s` passes; false on timeout. Not real-time.
  bool wait_readable(double timeout_s);
  /// Waits until the output queue is empty (TIOCOUTQ) or `timeout_s` passes; false on timeout.
  /// Not real-time.
  [[nodiscard]] bool drain(double timeout_s) const;
  /// Drops every byte received and not yet read (the kernel's buffer too). Not real-time.
  void discard_input();
  /// Keeps `fd` (the descriptor holding the device's advisory lock) open as long as the port.
  void adopt_lock(int fd) { lock_fd_ = fd; }

 protected:
  int fd_ = -1;
  int lock_fd_ = -1;  ///< holds the advisory lock (flock) on the device for the port's life
  std::string path_;
  std::string fallback_reason_;
};

/// Opens `path` at `baud`: libserialport when it accepts the port, else termios (a symlink such
/// as /dev/qbeam-arduino is resolved first). Before anything touches the port it takes an
/// advisory lock on the device (flock, non-blocking): root bypasses TIOCEXCL, the lock holds for
/// root too, and a second program is refused with a message naming the one holding it. Throws
/// SerialError.
std::unique_ptr<SerialPort> open_serial_port(const std::string& path, int baud);

/// One port as `qbeamd ports` lists it.
struct PortInfo {
  std::string name;
  std::string description;
  std::string transport;  ///< usb, native, bluetooth
  int usb_vid = -1;
  int usb_pid = -1;
  std::string manufacturer;
  std::string product;
  std::string serial_number;
  bool arduino = false;  ///< an Arduino's or a common clone's USB id
};

/// The system's serial ports (libserialport's enumeration). Throws SerialError.
std::vector<PortInfo> list_serial_ports();
/// Whether a USB VID:PID is an Arduino board or a common clone's USB-serial chip.
bool is_arduino_usb_id(int vid, int pid);

}  // namespace qbeam::daemon
