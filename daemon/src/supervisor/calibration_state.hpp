#pragma once
/// @file The rig's calibration as the daemon serves and applies it.

#include <filesystem>
#include <utility>

#include "plant/firmata/calibration.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

/// The rig's calibration as the API serves it. Any thread.
class CalibrationState {
 public:
  void set(const Calibration& calibration, bool saved) {
    const MutexLock lock(mutex_);
    calibration_ = calibration;
    saved_ = saved;
  }
  [[nodiscard]] std::pair<Calibration, bool> get() const {
    const MutexLock lock(mutex_);
    return {calibration_, saved_};
  }
  /// Saves `calibration` as `file` (atomically), then serves it and hands it to `plant`, from
  /// its next period: PUT /calibration and a rig's identification that corrected the linkage,
  /// one at a time, so that the file, what is served and what the plant runs agree. Throws what
  /// the write threw, with nothing changed.
  void replace(const Calibration& calibration, const std::filesystem::path& file, Plant& plant);

 private:
  Mutex writers_;  ///< orders replace(): file, state and plant
  mutable Mutex mutex_;
  Calibration calibration_ QBEAM_GUARDED_BY(mutex_);
  bool saved_ QBEAM_GUARDED_BY(mutex_) = false;
};

}  // namespace qbeam::daemon
