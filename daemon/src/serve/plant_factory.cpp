#include "serve/plant_factory.hpp"

#include <algorithm>

#include "common/error.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "plant/sim_plant.hpp"
#include "qbeam/core/random.hpp"

namespace qbeam::daemon {

namespace fs = std::filesystem;

/// The plant the configuration names. A saved calibration whose servo cannot reach the
/// configured angle limit lowers it (and the action range with it) in `config`.
MadePlant make_plant(ServeConfig& config, const fs::path& state_dir) {
  ExperimentConfig& experiment = config.experiment;
  const double length_m = experiment.plant.beam_length_m;
  MadePlant out;
  std::optional<Calibration> saved;
  try {
    saved = load_calibration(state_dir / "calibration.json", length_m,
                             experiment.plant.angle_limit_rad);
  } catch (const std::exception& e) {
    if (config.plant == PlantKind::kFirmata) {
      throw UsageError{std::string("calibration: ") +
                       e.what()};  // a wrong map moves the beam wrong
    }
    log(kLogWarning, std::string("calibration ignored on the simulated plant: ") + e.what());
  }
  out.saved_calibration = saved.has_value();
  out.calibration = saved.value_or(default_calibration(length_m));
  if (config.plant == PlantKind::kFirmata) {
    const double limit_rad =
        effective_angle_limit_rad(out.calibration, experiment.plant.angle_limit_rad);
    if (limit_rad < experiment.plant.angle_limit_rad) {
      log(kLogWarning, "calibration: the servo reaches ±" +
                           fixed(out.calibration.beam_limit_deg, 1) +
                           " deg of beam tilt; the angle limit (and the learned actions' range) "
                           "is that, not plant.angle_limit_deg " +
                           fixed(experiment.plant.angle_limit_rad / kRadPerDeg, 1));
      experiment.plant.angle_limit_rad = limit_rad;
      fit_actions_to_plant(experiment);
    }
    if (!saved) {
      log(kLogWarning, "no calibration.json in " + state_dir.string() +
                           ": using 0-1023 over the beam and servo level at 90 degrees; run "
                           "qbeamd calibrate first");
    }
    auto firmata =
        std::make_unique<FirmataPlant>(config.serial, config.rig, experiment, out.calibration);
    out.rig = firmata.get();
    out.plant = std::move(firmata);
  } else {
    auto sim = std::make_unique<SimPlant>(
        experiment, derive_seed(static_cast<std::uint64_t>(experiment.run.seed), 3));
    sim->stall_once(config.serve.sim_stall_after_s, config.serve.sim_stall_s);
    sim->set_sim_speed(config.serve.sim_speed);
    out.plant = std::move(sim);
  }
  return out;
}

}  // namespace qbeam::daemon
