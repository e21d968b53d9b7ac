#pragma once
/// @file Numbers as the daemon's text outputs (reports, CSVs, log lines, errors) print them.

#include <cstdio>
#include <sstream>
#include <string>

namespace qbeam::daemon {

/// `decimals` digits after the point: 0.3192 → "0.3192" at 4. A value that rounds to zero prints
/// without a sign ("0.0", not "-0.0" for -8e-16).
inline std::string fixed(double value, int decimals) {
  char buffer[64];  // NOLINT(cppcoreguidelines-avoid-c-arrays)
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  std::string text = buffer;
  if (text.front() == '-' && text.find_first_not_of("-0.") == std::string::npos) {
    text.erase(0, 1);
  }
  return text;
}

/// Up to 9 significant digits, no trailing zeros: for CSV cells and echoed input.
inline std::string shortest(double value) {
  std::ostringstream out;
  out.precision(9);
  out << value;
  return out.str();
}

}  // namespace qbeam::daemon
