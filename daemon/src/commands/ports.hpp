#pragma once
/// @file `qbeamd ports`: serial ports with USB VID:PID and product, Arduinos marked.

#include <iosfwd>

namespace qbeam::daemon {

int run_ports_command(bool as_json, std::ostream& out);

}  // namespace qbeam::daemon
