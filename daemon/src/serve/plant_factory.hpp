#pragma once
/// @file The plant the configuration names (the simulation, or the rig on its port), with the
/// saved calibration or the default.

#include <filesystem>
#include <memory>

#include "config/serve_config.hpp"
#include "plant/firmata/firmata_plant.hpp"
#include "plant/plant.hpp"

namespace qbeam::daemon {

/// The plant, with the calibration it started with (`saved`: from calibration.json).
struct MadePlant {
  std::unique_ptr<Plant> plant;
  FirmataPlant* rig = nullptr;  ///< the plant, when it is the rig
  Calibration calibration;
  bool saved_calibration = false;
};

/// The plant the configuration names. A saved calibration whose servo cannot reach the
/// configured angle limit lowers it (and the action range with it) in `config`.
MadePlant make_plant(ServeConfig& config, const std::filesystem::path& state_dir);

}  // namespace qbeam::daemon
