#pragma once
/// @file The plant the real-time loop drives: the in-process simulation, or the rig (rig/).

#include <array>
#include <cstdint>
#include <ctime>
#include <nlohmann/json.hpp>
#include <string_view>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/simulated_rig.hpp"

namespace qbeam::daemon {

struct Calibration;

/// Why the loop is in `safe`: an operator's E-stop, or what the plant reported.
enum class Fault : std::uint8_t {
  kNone,
  kEstop,
  kNoSample,     ///< no sensor report for too long
  kSerialError,  ///< a read or write failed
  kHangup,       ///< the port went away (cable pulled)
  kOutOfRange,   ///< the reading is off the calibrated beam
  kStuckSensor,  ///< the reading did not move while the beam tilted both ways
  kBoardReset,   ///< the board announced itself again: it rebooted and lost its setup
};
constexpr std::array<std::string_view, 8> kFaultNames{"none",         "estop",      "no_sample",
                                                      "serial_error", "hangup",     "out_of_range",
                                                      "stuck_sensor", "board_reset"};

/// What the loop reads and writes once a period. Implementations are equals: the simulated rig
/// here, the Firmata rig over serial in rig/firmata_plant.hpp.
class Plant {
 public:
  Plant() = default;
  Plant(const Plant&) = delete;
  Plant& operator=(const Plant&) = delete;
  Plant(Plant&&) = delete;
  Plant& operator=(Plant&&) = delete;
  virtual ~Plant() = default;

  /// The newest measurement. @note Must be real-time safe.
  virtual Measurement read() = 0;
  /// Commands the beam angle, rad. @note Must be real-time safe.
  virtual void write(double angle_rad) = 0;
  /// Whether the newest write() reached the plant whole (a rig: its servo message went out to the
  /// port, or the servo already held that command). @note Must be real-time safe.
  [[nodiscard]] virtual bool delivered() const { return true; }
  /// Places the ball for a trial start where the plant can (the simulation); false on a rig,
  /// where a trial starts wherever the ball is. @note Must be real-time safe.
  virtual bool place_ball(double /*position_m*/) { return false; }
  [[nodiscard]] virtual std::string_view name() const = 0;
  /// The first fault since the last reset_fault(); the loop latches `safe` on it.
  /// @note Must be real-time safe.
  [[nodiscard]] virtual Fault fault() const { return Fault::kNone; }
  /// Whether the plant can be controlled now (a rig: linked and reporting).
  /// @note Must be real-time safe.
  [[nodiscard]] virtual bool ready() const { return true; }
  /// Clears the latched fault; false while its cause persists. @note Must be real-time safe.
  virtual bool reset_fault() { return true; }

  /// status.plant of the API. Any thread.
  [[nodiscard]] virtual nlohmann::json describe() const = 0;
  /// A new calibration (the rig's; the simulation has none). Any thread.
  virtual void set_calibration(const Calibration& /*calibration*/) {}
};

/// The simulated rig, advanced by one control period of plant time at every read: the loop's
/// wall-clock period sets how fast plant time runs (the sim speed).
class SimPlant final : public Plant {
 public:
  SimPlant(const ExperimentConfig& config, std::uint64_t seed)
      : rig_(config.plant, config.sensor, seed), period_s_(config.learn.period_s) {}

  /// Fault injection: after `after_s` of wall time from the first read, one read blocks for
  /// `for_s` — the loop stalls, as it would on a hung driver (the watchdog's test). 0 = never.
  void stall_once(double after_s, double for_s) {
    stall_after_s_ = after_s;
    stall_for_s_ = for_s;
  }

  Measurement read() override {
    if (stall_after_s_ > 0.0) {
      stall_if_due();
    }
    if (started_) {
      rig_.advance(period_s_, command_rad_);
    }
    started_ = true;
    return rig_.measure();
  }
  void write(double angle_rad) override { command_rad_ = angle_rad; }
  bool place_ball(double position_m) override {
    rig_.place_ball(position_m);
    return true;
  }
  [[nodiscard]] std::string_view name() const override { return "sim"; }
  [[nodiscard]] nlohmann::json describe() const override {
    return {{"kind", "simulated"}, {"sim_speed", sim_speed_}};
  }
  void set_sim_speed(double speed) { sim_speed_ = speed; }
  [[nodiscard]] const SimulatedRig& rig() const { return rig_; }

 private:
  static double monotonic_s() {
    timespec ts{};
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
  }
  void stall_if_due() {
    const double now = monotonic_s();
    if (first_read_s_ == 0.0) {
      first_read_s_ = now;
    } else if (now - first_read_s_ >= stall_after_s_) {
      stall_after_s_ = 0.0;  // once
      const auto whole = static_cast<time_t>(stall_for_s_);
      timespec pause{whole, static_cast<long>((stall_for_s_ - static_cast<double>(whole)) * 1e9)};
      while (clock_nanosleep(CLOCK_MONOTONIC, 0, &pause, &pause) != 0) {
      }
    }
  }

  SimulatedRig rig_;
  double period_s_;
  double stall_after_s_ = 0.0;
  double stall_for_s_ = 0.0;
  double first_read_s_ = 0.0;
  double command_rad_ = 0.0;
  double sim_speed_ = 1.0;
  bool started_ = false;
};

}  // namespace qbeam::daemon
