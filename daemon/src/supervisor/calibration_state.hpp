#pragma once
/// @file The rig's calibration as the daemon serves and applies it.

#include <cstdint>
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
    ++version_;
  }
  [[nodiscard]] std::pair<Calibration, bool> get() const {
    const MutexLock lock(mutex_);
    return {calibration_, saved_};
  }
  /// The calibration with a count of the changes made to it so far: work that starts from it
  /// (a rig's identification) tells by the count whether it was replaced in the meantime.
  struct Versioned {
    Calibration calibration;
    std::uint64_t version = 0;
  };
  [[nodiscard]] Versioned versioned() const {
    const MutexLock lock(mutex_);
    return {calibration_, version_};
  }
  /// Saves `calibration` as `file` (atomically), then serves it and hands it to `plant`, from
  /// its next period: PUT /calibration and a rig's identification that corrected the linkage,
  /// one at a time, so that the file, what is served and what the plant runs agree. Throws what
  /// the write threw, with nothing changed.
  void replace(const Calibration& calibration, const std::filesystem::path& file, Plant& plant);
  /// replace(), only when the calibration is still the one of `version` (versioned()), after
  /// saving that one as `kept` (atomically): a correction worked out from one calibration never
  /// replaces another. Returns false, with nothing changed, when it was replaced since.
  bool replace_unchanged_since(std::uint64_t version, const Calibration& calibration,
                               const std::filesystem::path& file, const std::filesystem::path& kept,
                               Plant& plant);

 private:
  void save_and_apply(const Calibration& calibration, const std::filesystem::path& file,
                      Plant& plant) QBEAM_REQUIRES(writers_);

  Mutex writers_;  ///< orders replace(): file, state and plant
  mutable Mutex mutex_;
  Calibration calibration_ QBEAM_GUARDED_BY(mutex_);
  bool saved_ QBEAM_GUARDED_BY(mutex_) = false;
  std::uint64_t version_ QBEAM_GUARDED_BY(mutex_) = 0;
};

}  // namespace qbeam::daemon
