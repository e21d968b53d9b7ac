#pragma once
/// @file serve's main thread after start: housekeeping until a signal or the configured
/// duration, and the one way out, which levels the beam before the loop stops.

#include <csignal>
#include <functional>

#include "loop/loop_handle.hpp"
#include "plant/firmata/firmata_plant.hpp"
#include "rt/thread.hpp"
#include "supervisor/supervisor.hpp"

namespace qbeam::daemon {

/// What housekeep_until_signal returns when a commissioning asks for the rig.
inline constexpr int kCommissionAsked = -1;

/// Every 10 ms: the supervisor's tick; until SIGTERM or SIGINT (returned), `duration_s` of
/// wall time (0 returned; 0 s = no limit) or a commissioning asked for (kCommissionAsked).
/// SIGHUP calls `reload` and carries on.
int housekeep_until_signal(const sigset_t& signals, Supervisor& supervisor, double duration_s,
                           double wall_period_s, const std::function<void()>& reload);

/// Every exit path ends here: command level, wait until the plant has taken it (the rig: the
/// servo message written to the port), bounded by 2 periods + 0.5 s; then stop the loop (join
/// `thread`) and, on the rig, wait for the port's output to drain. Logs when the beam could not
/// be levelled.
void level_and_stop(LoopHandle& loop, rt::FifoThread& thread, FirmataPlant* rig,
                    double wall_period_s);

}  // namespace qbeam::daemon
