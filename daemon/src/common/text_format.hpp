#pragma once
/// @file Numbers as the daemon's text outputs (reports, CSVs, log lines, errors) print them.

#include <cstdio>
#include <sstream>
#include <string>

namespace qbeam::daemon {

/// `decimals` digits after the point: 0.3192 → "0.3192" at 4.
inline std::string fixed(double value, int decimals) {
  char buffer[64];  // NOLINT(cppcoreguidelines-avoid-c-arrays)
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}

/// Up to 9 significant digits, no trailing zeros: for CSV cells and echoed input.
inline std::string shortest(double value) {
  std::ostringstream out;
  out.precision(9);
  out << value;
  return out.str();
}

}  // namespace qbeam::daemon
