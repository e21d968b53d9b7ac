#pragma once
/// @file The PM QoS request the daemon holds while it runs.

#include <string>

namespace qbeam::daemon {

/// A PM QoS request on /dev/cpu_dma_latency: the kernel keeps every CPU out of idle states
/// whose exit takes longer than the bound while the descriptor stays open (cyclictest does the
/// same; without it each wake-up of the loop pays the exit from a deep idle state).
class PmQosRequest {
 public:
  /// Holds /dev/cpu_dma_latency at `latency_us` (-1: off); logs why when it cannot.
  explicit PmQosRequest(int latency_us);
  PmQosRequest(const PmQosRequest&) = delete;
  PmQosRequest& operator=(const PmQosRequest&) = delete;
  PmQosRequest(PmQosRequest&&) = delete;
  PmQosRequest& operator=(PmQosRequest&&) = delete;
  ~PmQosRequest();
  [[nodiscard]] bool held() const { return fd_ >= 0; }
  [[nodiscard]] int latency_us() const { return latency_us_; }
  [[nodiscard]] const std::string& error() const { return error_; }

 private:
  int fd_ = -1;
  int latency_us_ = -1;
  std::string error_;
};

}  // namespace qbeam::daemon
