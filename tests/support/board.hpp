#pragma once
// A board on a pseudo-terminal with the simulated ball and beam behind it, as the rig's tests
// see it: the fake Uno (tests/support/fake_arduino.hpp: fast, and with faults a firmware cannot
// make) or the emulated Uno running the real StandardFirmata (tests/uno/emulated_uno.hpp: the
// firmware's own timing). The rig suite runs on both, chosen by a parameter.

#include <fcntl.h>
#include <pthread.h>
#include <pty.h>
#include <sched.h>
#include <termios.h>
#include <unistd.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "qbeam/core/experiment_config.hpp"

namespace qbeam::test {

class Board {
 public:
  Board() = default;
  Board(const Board&) = delete;
  Board& operator=(const Board&) = delete;
  Board(Board&&) = delete;
  Board& operator=(Board&&) = delete;
  virtual ~Board() = default;

  /// The board's port (/dev/pts/N).
  virtual std::string path() = 0;
  /// Points `link` (a symlink, like /dev/qbeam-arduino) at the current port.
  void link_at(const std::filesystem::path& link) {
    const std::filesystem::path tmp = link.string() + ".new";
    std::filesystem::remove(tmp);
    std::filesystem::create_symlink(path(), tmp);
    std::filesystem::rename(tmp, link);
  }
  /// The cable is pulled: the pseudo-terminal goes away.
  virtual void unplug() = 0;
  /// Plugged in again: a new pseudo-terminal (a new path, as a USB device may get).
  virtual void plug_in() = 0;
  /// Raw bytes onto the line towards the host, between the board's messages.
  virtual void inject(const std::vector<std::uint8_t>& bytes) = 0;
  virtual void place_ball(double position_m) = 0;
  /// A hand holding the ball at `position_m` (NaN: let go).
  virtual void hold_ball(double position_m) = 0;
  /// How often the host opened the port.
  [[nodiscard]] virtual int opens() const = 0;
  /// Servo commands the host sent.
  [[nodiscard]] virtual int servo_writes() const = 0;
  /// Where the servo is told to go, degrees (90: the middle of its range).
  [[nodiscard]] virtual double servo_deg() const = 0;
  [[nodiscard]] virtual double position_m() = 0;
};

/// The board's side of a new pseudo-terminal, raw, non-blocking and not inherited by children,
/// in `master`; returns the port's path (/dev/pts/N). Nobody has the port open yet: the master
/// reads POLLHUP until the host opens it.
inline std::string open_board_pty(int& master) {
  int slave = -1;
  if (openpty(&master, &slave, nullptr, nullptr, nullptr) != 0) {
    throw std::runtime_error("openpty failed");
  }
  termios tio{};
  tcgetattr(slave, &tio);
  cfmakeraw(&tio);
  tcsetattr(slave, TCSANOW, &tio);
  std::array<char, 128> name{};
  if (ttyname_r(slave, name.data(), name.size()) != 0) {
    ::close(slave);
    throw std::runtime_error("ttyname_r failed on the pty");
  }
  ::close(slave);
  fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
  fcntl(master, F_SETFD, FD_CLOEXEC);  // a daemon forked by the test must not hold the board
  return name.data();
}

/// A board is hardware: nothing on the host starves it. Its thread (the caller) takes SCHED_FIFO
/// at a priority below the daemon's loop (80), where the process may; otherwise it stays as it is.
inline void run_as_hardware() {
  sched_param param{};
  param.sched_priority = 10;
  (void)pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
}

enum class BoardKind { fake, uno };

/// A bench rig's non-idealities behind the emulated Uno (tests/uno/emulated_uno.hpp); the fake
/// Uno has none.
struct BenchFlaws {
  double backlash_deg = 0.0;
  double deadband_us = 0.0;
  double nonlinearity = 0.0;
  double dropout_every_s = 0.0;
  double dropout_s = 0.004;
};

/// How the servo's horn turns the beam, on both boards: a rig's linkage that its calibration must
/// find (the default calibration's: 1:1, level at 90°).
struct Linkage {
  double servo_deg_per_beam_deg = 1.0;
  double servo_level_deg = 90.0;  ///< the servo angle at which the beam is level
  /// The beam's angle for a servo angle, rad.
  [[nodiscard]] double beam_rad(double servo_deg) const {
    return (servo_deg - servo_level_deg) / servo_deg_per_beam_deg * 3.14159265358979323846 / 180.0;
  }
};

struct BoardOptions {
  bool resets_on_open = true;  ///< false: a board that does not reset (nor announce) on open
  double ball_start_m = 0.10;
  double fake_boot_delay_s = 0.3;  ///< the fake's; the emulated Uno boots as the firmware does
  ExperimentConfig config;         ///< the plant and sensor behind the board
  BenchFlaws flaws;                ///< the emulated Uno's only
  Linkage linkage;
};

std::unique_ptr<Board> make_board(BoardKind kind, const BoardOptions& options = {});

/// For INSTANTIATE_TEST_SUITE_P's names.
inline std::string board_name(BoardKind kind) { return kind == BoardKind::fake ? "Fake" : "Uno"; }

}  // namespace qbeam::test
