#include "common/blocked_signals.hpp"

#include <pthread.h>

#include <cmath>
#include <ctime>

namespace qbeam::daemon {

BlockedSignals::BlockedSignals(std::initializer_list<int> signals, bool restore_at_end)
    : restore_at_end_(restore_at_end) {
  sigemptyset(&signals_);
  for (const int signal : signals) {
    sigaddset(&signals_, signal);
  }
  pthread_sigmask(SIG_BLOCK, &signals_, &old_);
}

BlockedSignals::~BlockedSignals() {
  if (restore_at_end_) {
    pthread_sigmask(SIG_SETMASK, &old_, nullptr);
  }
}

int BlockedSignals::wait(double timeout_s) const {
  const double whole_s = std::floor(timeout_s);
  const timespec wait{static_cast<std::time_t>(whole_s),
                      static_cast<long>((timeout_s - whole_s) * 1e9)};
  const int signal = sigtimedwait(&signals_, nullptr, &wait);
  return signal > 0 ? signal : 0;
}

}  // namespace qbeam::daemon
