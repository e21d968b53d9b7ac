#pragma once
/// @file serve's main thread once the rig is handed over to a commissioning (POST
/// /api/v1/commissioning): `qbeamd commission` on the rig's port as a child process, its output
/// into the supervisor's Commissioning record, while the API stays up. The loop has stopped with
/// the beam level and the port is closed before this runs.

#include <csignal>

#include "config/serve_config.hpp"
#include "supervisor/supervisor.hpp"

namespace qbeam::daemon {

/// Runs `request` until the command ends or is asked to stop (POST /commissioning/stop, the
/// e-stop), each recorded; 0 then. SIGTERM or SIGINT stops it too and is returned (the daemon
/// exits). systemd's watchdog is fed and its status says so meanwhile.
int run_commissioning(const sigset_t& signals, Supervisor& supervisor,
                      const CommissionRequest& request, const ServeOptions& options,
                      const ServeConfig& config);

}  // namespace qbeam::daemon
