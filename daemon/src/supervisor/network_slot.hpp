#pragma once
/// @file The network the daemon has installed, with its document as it was saved or uploaded (so
/// that download → upload → download is identical). Any thread.

#include <mutex>
#include <optional>
#include <string>
#include <utility>

#include "qbeam/core/mlp.hpp"

namespace qbeam::daemon {

class NetworkSlot {
 public:
  void set(const Mlp& network, std::string document) {
    const std::lock_guard<std::mutex> lock(mutex_);
    network_ = network;
    document_ = std::move(document);
  }
  [[nodiscard]] std::optional<Mlp> network() const {
    const std::lock_guard<std::mutex> lock(mutex_);
    return network_;
  }
  /// Empty when there is none.
  [[nodiscard]] std::string document() const {
    const std::lock_guard<std::mutex> lock(mutex_);
    return document_;
  }

 private:
  mutable std::mutex mutex_;
  std::optional<Mlp> network_;
  std::string document_;
};

}  // namespace qbeam::daemon
