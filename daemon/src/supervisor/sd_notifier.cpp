#include "supervisor/sd_notifier.hpp"

#include <systemd/sd-daemon.h>

#include <algorithm>

namespace qbeam::daemon {

SdNotifier::SdNotifier() { watchdog_ = sd_watchdog_enabled(0, &watchdog_usec_) > 0; }

void SdNotifier::tick(std::int64_t now_ns, std::int64_t heartbeat_ns, double wall_period_s,
                      const std::string& status_line) {
  if (!ready_ && heartbeat_ns != 0) {
    ready_ = true;
    sd_notify(0, "READY=1");
  }
  if (status_line != last_status_) {
    last_status_ = status_line;
    sd_notify(0, ("STATUS=" + status_line).c_str());
  }
  const bool fresh =
      now_ns - heartbeat_ns < static_cast<std::int64_t>(std::max(0.5, 20 * wall_period_s) * 1e9);
  if (watchdog_ && fresh &&
      now_ns - last_ping_ns_ > static_cast<std::int64_t>(watchdog_usec_) * 500) {
    sd_notify(0, "WATCHDOG=1");
    last_ping_ns_ = now_ns;
  }
}

void SdNotifier::stopping() { sd_notify(0, "STOPPING=1"); }

void SdNotifier::reloading() { sd_notify(0, "RELOADING=1"); }

void SdNotifier::ready() { sd_notify(0, "READY=1"); }

void SdNotifier::status(const std::string& line) { sd_notify(0, ("STATUS=" + line).c_str()); }

void SdNotifier::feed_watchdog() { sd_notify(0, "WATCHDOG=1"); }

}  // namespace qbeam::daemon
