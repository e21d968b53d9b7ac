#include "supervisor/calibration_state.hpp"

#include <nlohmann/json.hpp>

#include "common/atomic_file.hpp"

namespace qbeam::daemon {

void CalibrationState::replace(const Calibration& calibration, const std::filesystem::path& file,
                               Plant& plant) {
  const MutexLock lock(writers_);
  write_file_atomically(file, calibration_to_json(calibration).dump(2) + "\n");
  set(calibration, true);
  plant.set_calibration(calibration);
}

}  // namespace qbeam::daemon
