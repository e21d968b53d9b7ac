#pragma once
// A ControlLoop on the simulated plant (or any plant) with its one LoopHandle: the loop's side
// stepped by the test (step(), run()), the other side used as the daemon's threads use it.

#include <memory>

#include "loop/loop_handle.hpp"
#include "plant/sim_plant.hpp"
#include "qbeam/core/random.hpp"

namespace qbeam::test {

class TestLoop {
 public:
  TestLoop(const ExperimentConfig& config, std::unique_ptr<daemon::Plant> plant)
      : loop_(config, std::move(plant)), handle_(loop_) {}
  /// The simulated plant seeded as serve seeds it.
  explicit TestLoop(const ExperimentConfig& config, std::uint64_t plant_seed = derive_seed(1, 3))
      : TestLoop(config, std::make_unique<daemon::SimPlant>(config, plant_seed)) {}

  // The loop's thread: the test plays it for each period it steps.
  void step() {
    const OnThread as_loop(rt::loop_thread);
    loop_.step();
  }
  void run(double wall_period_s) { loop_.run(wall_period_s); }

  // Every other thread: the handle.
  daemon::LoopHandle& handle() { return handle_; }
  daemon::LoopHandle* operator->() { return &handle_; }

 private:
  daemon::ControlLoop loop_;
  daemon::LoopHandle handle_;
};

}  // namespace qbeam::test
