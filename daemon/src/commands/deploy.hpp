#pragma once
/// @file `qbeamd deploy`: what `qbeamd experiment --out DIR` learned, put into a running daemon
/// (a rig's) through its API: PUT /q, PUT /network, each tested by that daemon's gate on its own
/// plant model, then the mode that drives with it.

#include <iosfwd>
#include <string>

namespace qbeam::daemon {

struct DeployOptions {
  std::string from_dir;  ///< holds q.json and network.json (either may be absent, not both)
  std::string to_url = "http://127.0.0.1:8080";
  std::string token_file;        ///< or $QBEAM_API_TOKEN
  std::string mode = "network";  ///< network, tabular or none (install only)
  bool accept_failed_gate = false;
  double timeout_s = 30.0;  ///< per request; the gate's test runs inside the upload's
};

/// 0 when everything was installed and the mode is set; 1 when the daemon refused something
/// (its message printed), 2 for bad options or files.
int run_deploy_command(const DeployOptions& options, std::ostream& out);

}  // namespace qbeam::daemon
