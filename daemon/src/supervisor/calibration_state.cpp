#include "supervisor/calibration_state.hpp"

#include <nlohmann/json.hpp>

#include "common/atomic_file.hpp"

namespace qbeam::daemon {

void CalibrationState::replace(const Calibration& calibration, const std::filesystem::path& file,
                               Plant& plant) {
  const MutexLock lock(writers_);
  save_and_apply(calibration, file, plant);
}

bool CalibrationState::replace_unchanged_since(std::uint64_t version,
                                               const Calibration& calibration,
                                               const std::filesystem::path& file,
                                               const std::filesystem::path& kept, Plant& plant) {
  const MutexLock lock(writers_);
  const Versioned now = versioned();
  if (now.version != version) {
    return false;
  }
  write_file_atomically(kept, calibration_to_json(now.calibration).dump(2) + "\n");
  save_and_apply(calibration, file, plant);
  return true;
}

void CalibrationState::save_and_apply(const Calibration& calibration,
                                      const std::filesystem::path& file, Plant& plant) {
  write_file_atomically(file, calibration_to_json(calibration).dump(2) + "\n");
  set(calibration, true);
  plant.set_calibration(calibration);
}

}  // namespace qbeam::daemon
