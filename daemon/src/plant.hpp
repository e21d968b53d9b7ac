#pragma once
/// @file The plant the real-time loop drives: the in-process simulation, or (later) the rig.

#include <string_view>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/simulated_rig.hpp"

namespace qbeam::daemon {

/// What the loop reads and writes once a period. Implementations are equals: the simulated rig
/// here, the Firmata rig over serial next.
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
  /// Places the ball for a trial start where the plant can (the simulation); false on a rig,
  /// where a trial starts wherever the ball is. @note Must be real-time safe.
  virtual bool place_ball(double /*position_m*/) { return false; }
  [[nodiscard]] virtual std::string_view name() const = 0;
};

/// The simulated rig, advanced by one control period of plant time at every read: the loop's
/// wall-clock period sets how fast plant time runs (the sim speed).
class SimPlant final : public Plant {
 public:
  SimPlant(const ExperimentConfig& config, std::uint64_t seed)
      : rig_(config.plant, config.sensor, seed), period_s_(config.learn.period_s) {}

  Measurement read() override {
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
  [[nodiscard]] const SimulatedRig& rig() const { return rig_; }

 private:
  SimulatedRig rig_;
  double period_s_;
  double command_rad_ = 0.0;
  bool started_ = false;
};

}  // namespace qbeam::daemon
