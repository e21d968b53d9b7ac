#pragma once
/// @file Numbers as the daemon's text outputs (reports, CSVs, log lines, errors) print them.

#include <charconv>
#include <cmath>
#include <cstdio>
#include <istream>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>

namespace qbeam::daemon {

/// "a, b, c": names for an error message that lists what is allowed.
template <class Names>
std::string comma_list(const Names& names) {
  std::string list;
  for (const auto& name : names) {
    list.append(list.empty() ? "" : ", ").append(name);
  }
  return list;
}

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

/// The whole of `text` as a finite number ("1.5", "-2e-3"); nothing for "", "1.5x", "nan", "inf".
/// For numbers read from files people write (profiles, records).
inline std::optional<double> parse_number(std::string_view text) {
  double value = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size() ||
      !std::isfinite(value)) {
    return std::nullopt;
  }
  return value;
}

/// Calls `f(line_number, line)` for each line of `in` (1-based; a Windows line end's '\r'
/// dropped): the loop of every CSV a person hands the commands.
template <class F>
void for_each_line(std::istream& in, F&& f) {
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') {
      line.pop_back();
    }
    f(line_number, line);
  }
}

/// Up to 9 significant digits, no trailing zeros: for CSV cells and echoed input.
inline std::string shortest(double value) {
  std::ostringstream out;
  out.precision(9);
  out << value;
  return out.str();
}

}  // namespace qbeam::daemon
