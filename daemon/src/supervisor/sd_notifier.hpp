#pragma once
/// @file systemd's notifications: READY=1 once the loop runs, STATUS= when it changes, and
/// WATCHDOG=1 at half the interval while the loop's heartbeat is fresh. The housekeeping thread.

#include <cstdint>
#include <string>

namespace qbeam::daemon {

class SdNotifier {
 public:
  SdNotifier();
  /// `heartbeat_ns`: when the loop last finished a period (0: not yet).
  void tick(std::int64_t now_ns, std::int64_t heartbeat_ns, double wall_period_s,
            const std::string& status_line);
  static void stopping();
  /// RELOADING=1 and READY=1 around a reload (Type=notify's reload protocol).
  static void reloading();
  static void ready();
  /// STATUS= of its own, and WATCHDOG=1 when the loop is not running to earn it (a
  /// commissioning holds the rig).
  static void status(const std::string& line);
  static void feed_watchdog();

 private:
  bool ready_ = false;
  bool watchdog_ = false;
  std::uint64_t watchdog_usec_ = 0;
  std::int64_t last_ping_ns_ = 0;
  std::string last_status_;
};

}  // namespace qbeam::daemon
