#include "serve/pm_qos.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>

#include "common/log.hpp"

namespace qbeam::daemon {

PmQosRequest::PmQosRequest(int latency_us) {
  if (latency_us < 0) {
    error_ = "off (serve.cpu_dma_latency_us = -1)";
    return;
  }
  fd_ = ::open("/dev/cpu_dma_latency", O_RDWR | O_CLOEXEC);
  const auto value = static_cast<std::int32_t>(latency_us);
  if (fd_ < 0 || ::write(fd_, &value, sizeof value) != static_cast<ssize_t>(sizeof value)) {
    error_ = std::string("/dev/cpu_dma_latency: ") + std::strerror(errno);
    if (fd_ >= 0) {
      ::close(fd_);
      fd_ = -1;
    }
    log(kLogWarning, "PM QoS not held (" + error_ +
                         "): idle CPUs may take deep idle states and every wake-up of the "
                         "loop pays their exit latency");
    return;
  }
  latency_us_ = latency_us;
}
PmQosRequest::~PmQosRequest() {
  if (fd_ >= 0) {
    ::close(fd_);  // the request ends with the descriptor
  }
}

}  // namespace qbeam::daemon
