#pragma once
/// @file `qbeamd serve`: the real-time loop on a plant, with housekeeping and the API, until
/// SIGTERM or SIGINT.

#include "config/serve_config.hpp"

namespace qbeam::daemon {

/// Runs the daemon; returns the exit status.
int run_serve_command(const ServeOptions& options);

}  // namespace qbeam::daemon
