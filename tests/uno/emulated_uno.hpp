#pragma once
// An Arduino Uno emulated by simavr, running an unmodified StandardFirmata build, with the core
// plant model wired to its pins:
// - UART0 is a pseudo-terminal the daemon opens as it would /dev/ttyACM0; opening it resets the
//   AVR, as the DTR line of a real Uno does, and the board boots after the bootloader's wait;
// - the servo on D9: the pulse width is measured from the pin's edges in CPU cycles and mapped
//   to the servo's angle (544–2400 µs over 0–180°, the Servo library's range), which the plant's
//   servo then follows with its lag and rate limit;
// - the ball's position drives the ADC on A0 (0–5 V over the beam's length).
// The emulation is paced to real time; time_ratio() tells how much faster it could run.

#include <array>
#include <atomic>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <limits>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/simulated_rig.hpp"
#include "support/board.hpp"

struct avr_t;
struct avr_irq_t;

namespace qbeam::test {

class EmulatedUno : public Board {
 public:
  struct Options {
    std::filesystem::path firmware_hex;  ///< an Intel HEX build for the ATmega328P
    /// After a reset the Uno's bootloader (optiboot) waits about 1 s for an upload before it
    /// starts the sketch.
    double boot_delay_s = 1.0;
    bool reset_on_open = true;  ///< false: a board whose auto-reset is cut (or a clone without)
    double ball_start_m = 0.10;
    std::uint64_t seed = 11;
    // A bench rig's non-idealities (all off by default): play between the servo's horn and the
    // beam, a servo that ignores pulse changes smaller than its dead band, a rail a few percent
    // nonlinear, and a wiper that loses contact now and then, reading 0 V.
    double backlash_deg =
        0.0;  ///< total play, servo degrees: the beam moves once the horn has crossed it
    double deadband_us = 0.0;   ///< pulse-width changes smaller than this are ignored
    double nonlinearity = 0.0;  ///< the rail's reading bows by this fraction of its span mid-rail
    double dropout_every_s = 0.0;  ///< a dropout starts this often on average (0: never)
    double dropout_s = 0.004;      ///< and lasts this long
    Linkage linkage;               ///< horn to beam
  };

  EmulatedUno(const Options& options, const ExperimentConfig& config);
  explicit EmulatedUno(const Options& options) : EmulatedUno(options, ExperimentConfig{}) {}
  ~EmulatedUno() override;

  /// The board's port (/dev/pts/N).
  std::string path() override;
  /// The cable is pulled: the pseudo-terminal goes away and the board loses power.
  void unplug() override;
  /// Plugged in again: a new pseudo-terminal, and the board powers up (boots).
  void plug_in() override;
  /// Raw bytes onto the line towards the host, as noise on a cable would put there.
  void inject(const std::vector<std::uint8_t>& bytes) override;
  /// Raw bytes onto the line inside the next analog report, between its two data bytes: noise
  /// that a decoder cannot tell from a reading when the bytes look like data.
  void inject_inside_report(const std::vector<std::uint8_t>& bytes);
  void place_ball(double position_m) override;
  /// A hand holding the ball at `position_m` (NaN: let go).
  void hold_ball(double position_m) override;

  // What the host did, read off the line (host to board).
  [[nodiscard]] int opens() const override { return opens_; }
  [[nodiscard]] int servo_writes() const override { return servo_writes_; }
  // What the board did, measured on its pins and its line (board to host).
  /// The servo pulse on D9 as a servo follows it: the median of the last three, µs (0 before the
  /// first).
  [[nodiscard]] double servo_pulse_us() const { return pulse_us_; }
  /// The angle a standard servo turns to for that pulse, degrees.
  [[nodiscard]] double servo_deg() const override;
  /// Pulses seen on D9 since start.
  [[nodiscard]] long servo_pulses() const { return pulses_; }
  /// The spacing of the analog reports (A0) since the last clear, in the AVR's time.
  struct Intervals {
    long count = 0;
    double sum_ms = 0.0;
    double min_ms = std::numeric_limits<double>::infinity();
    double max_ms = 0.0;
    [[nodiscard]] double mean_ms() const {
      return count == 0 ? 0.0 : sum_ms / static_cast<double>(count);
    }
  };
  [[nodiscard]] Intervals report_intervals();
  void clear_report_intervals();
  [[nodiscard]] long reports() const { return reports_; }
  /// Bytes the board sent from its boot until the first analog report (the banner etc.).
  [[nodiscard]] std::vector<std::uint8_t> boot_output();
  [[nodiscard]] double position_m() override;
  /// The AVR's emulated time, s.
  [[nodiscard]] double emulated_s() const { return static_cast<double>(emulated_ns_) * 1e-9; }
  /// Emulated time over the wall-clock time spent emulating it (excluding the pacing's sleeps):
  /// how many times real time this machine can run the Uno.
  [[nodiscard]] double time_ratio() const;

 private:
  void open_pty_locked();
  void close_master_locked();
  void power_up_locked();
  void run();
  void step_locked();
  void feed_board_locked();
  void host_byte_locked(std::uint8_t b);
  void board_byte_locked(std::uint8_t b);
  static void on_uart_output(avr_irq_t* irq, std::uint32_t value, void* self);
  static void on_uart_xon(avr_irq_t* irq, std::uint32_t value, void* self);
  static void on_uart_xoff(avr_irq_t* irq, std::uint32_t value, void* self);
  static void on_servo_pin(avr_irq_t* irq, std::uint32_t value, void* self);

  const Options options_;
  const ExperimentConfig config_;
  std::vector<std::uint8_t> flash_image_;
  std::mutex mutex_;
  avr_t* avr_ = nullptr;
  avr_irq_t* uart_in_ = nullptr;
  avr_irq_t* adc0_ = nullptr;
  SimulatedRig rig_;
  int master_ = -1;
  std::string path_;
  bool host_open_ = false;
  bool powered_ = false;
  std::int64_t running_at_ns_ = 0;  ///< the sketch runs from here (after the bootloader's wait)
  std::atomic<std::int64_t> emulated_ns_{0};
  std::int64_t plant_ns_ = 0;
  std::uint64_t chunk_cycle_ = 0;  ///< the AVR's cycle count when the current chunk began
  std::atomic<std::int64_t> busy_ns_{0};
  std::deque<std::uint8_t> to_board_;
  std::vector<std::uint8_t> to_host_;
  std::vector<std::uint8_t> injected_;         ///< inject()'s bytes, waiting for a message boundary
  std::vector<std::uint8_t> injected_inside_;  ///< waiting for a report's first data byte
  bool xon_ = true;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  // host-to-board sniffer
  std::uint8_t host_command_ = 0;
  int host_need_ = 0;
  bool host_sysex_ = false;
  // board-to-host sniffer
  std::uint8_t board_command_ = 0;
  int board_need_ = 0;
  bool board_sysex_ = false;
  std::int64_t last_report_ns_ = -1;
  bool boot_recording_ = false;
  std::vector<std::uint8_t> boot_output_;
  // the servo
  std::uint64_t rise_cycle_ = 0;
  bool pin_high_ = false;
  std::array<double, 3> recent_us_{};  ///< the last three pulses, µs
  std::atomic<double> pulse_us_{0.0};
  std::atomic<long> pulses_{0};
  double beam_command_rad_ = 0.0;
  double horn_rad_ = 0.0;           ///< where the servo's horn is told to go (before the play)
  double deadband_pulse_us_ = 0.0;  ///< the pulse width the servo follows (its dead band)
  std::int64_t dropout_until_ns_ = 0;
  std::uint64_t dropout_draws_ = 0;  ///< the dropouts' stream (a hash of it, deterministic)
  double held_m_ = std::numeric_limits<double>::quiet_NaN();
  // counters
  std::atomic<int> opens_{0};
  std::atomic<int> servo_writes_{0};
  Intervals intervals_;
  std::atomic<long> reports_{0};
};

}  // namespace qbeam::test
