#pragma once
/// @file The network the daemon has installed, with its document as it was saved or uploaded (so
/// that download → upload → download is identical). Any thread.

#include <optional>
#include <string>
#include <utility>

#include "qbeam/core/mlp.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

class NetworkSlot {
 public:
  void set(const Mlp& network, std::string document) {
    const MutexLock lock(mutex_);
    network_ = network;
    document_ = std::move(document);
  }
  [[nodiscard]] std::optional<Mlp> network() const {
    const MutexLock lock(mutex_);
    return network_;
  }
  /// Empty when there is none.
  [[nodiscard]] std::string document() const {
    const MutexLock lock(mutex_);
    return document_;
  }

 private:
  mutable Mutex mutex_;
  std::optional<Mlp> network_ QBEAM_GUARDED_BY(mutex_);
  std::string document_ QBEAM_GUARDED_BY(mutex_);
};

}  // namespace qbeam::daemon
