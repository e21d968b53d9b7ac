#pragma once
/// @file `qbeamd params`: every declared key (experiment, serve.*, rig.*) with unit, default and
/// bounds.

#include <iosfwd>

namespace qbeam::daemon {

/// As a Markdown table (docs/PARAMETERS.md) or one line each.
int run_params_command(bool markdown, std::ostream& out);

}  // namespace qbeam::daemon
