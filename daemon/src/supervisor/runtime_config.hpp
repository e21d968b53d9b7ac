#pragma once
/// @file The configuration as it is now: the keys PATCH /config may change take effect with the
/// next session. Any thread.

#include "config/serve_config.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

class RuntimeConfig {
 public:
  explicit RuntimeConfig(ServeConfig config) : config_(std::move(config)) {}
  [[nodiscard]] ServeConfig get() const {
    const MutexLock lock(mutex_);
    return config_;
  }
  /// What `pick` takes from the configuration, under the lock, without copying the rest (for
  /// the housekeeping tick, which reads one key 200 times a second).
  template <class Pick>
  [[nodiscard]] auto read(const Pick& pick) const {
    const MutexLock lock(mutex_);
    return pick(config_);
  }
  /// Replaces the configuration with what `change` makes of a copy, unless it throws.
  template <class Change>
  void update(const Change& change) {
    const MutexLock lock(mutex_);
    ServeConfig next = config_;
    change(next);
    config_ = std::move(next);
  }

 private:
  mutable Mutex mutex_;
  ServeConfig config_ QBEAM_GUARDED_BY(mutex_);
};

}  // namespace qbeam::daemon
