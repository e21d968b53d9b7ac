#pragma once
/// @file The in-process simulated plant: the default, so that everything runs with no hardware.

#include <cstdint>
#include <ctime>
#include <nlohmann/json.hpp>

#include "common/clock.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/simulated_rig.hpp"

namespace qbeam::daemon {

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

  Measurement read() QBEAM_REQUIRES(rt::loop_thread) override {
    if (stall_after_s_ > 0.0) {
      stall_if_due();
    }
    if (started_) {
      rig_.advance(period_s_, command_rad_);
    }
    started_ = true;
    return rig_.measure();
  }
  void write(double angle_rad) QBEAM_REQUIRES(rt::loop_thread) override {
    command_rad_ = angle_rad;
  }
  bool place_ball(double position_m) QBEAM_REQUIRES(rt::loop_thread) override {
    rig_.place_ball(position_m);
    return true;
  }
  void reseed(std::uint64_t seed) QBEAM_REQUIRES(rt::loop_thread) override { rig_.reseed(seed); }
  void set_period(double period_s) QBEAM_REQUIRES(rt::loop_thread) override {
    period_s_ = period_s;
  }
  [[nodiscard]] PlantKind kind() const override { return PlantKind::kSim; }
  [[nodiscard]] nlohmann::json describe() const QBEAM_EXCLUDES(rt::loop_thread) override {
    return {{"kind", "simulated"}, {"sim_speed", sim_speed_}};
  }
  void set_sim_speed(double speed) { sim_speed_ = speed; }
  [[nodiscard]] const SimulatedRig& rig() const { return rig_; }

 private:
  void stall_if_due() {
    const double now = static_cast<double>(monotonic_ns()) * 1e-9;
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
