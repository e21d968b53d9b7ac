#include "qbeam/core/params.hpp"

#include <charconv>
#include <cmath>
#include <sstream>

namespace qbeam {
namespace {

std::string quoted(std::string_view text) { return "'" + std::string(text) + "'"; }

std::string join_choices(std::span<const std::string_view> choices) {
  std::string out;
  for (std::size_t i = 0; i < choices.size(); ++i) {
    out += (i == 0 ? "" : ", ");
    out += choices[i];
  }
  return out;
}

std::string shortest(double value) {
  std::ostringstream out;
  out.precision(10);
  out << value;
  return out.str();
}

}  // namespace

std::optional<std::string> parse_param_value(const ParamSpec& spec, std::string_view text,
                                             double& edge_value) {
  const std::string key(spec.key);
  switch (spec.kind) {
    case ParamKind::kBoolean:
      if (text == "true" || text == "1" || text == "on" || text == "yes") {
        edge_value = 1.0;
        return std::nullopt;
      }
      if (text == "false" || text == "0" || text == "off" || text == "no") {
        edge_value = 0.0;
        return std::nullopt;
      }
      return key + ": " + quoted(text) + " is not a boolean (true or false)";
    case ParamKind::kChoice:
      for (std::size_t i = 0; i < spec.choices.size(); ++i) {
        if (spec.choices[i] == text) {
          edge_value = static_cast<double>(i);
          return std::nullopt;
        }
      }
      return key + ": " + quoted(text) + " is not one of " + join_choices(spec.choices);
    case ParamKind::kReal:
    case ParamKind::kInteger:
      break;
  }
  double value = 0.0;
  const char* begin = text.data();
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(begin, end, value);
  if (text.empty() || ec != std::errc() || ptr != end || !std::isfinite(value)) {
    return key + ": " + quoted(text) + " is not a finite number";
  }
  if (spec.kind == ParamKind::kInteger && value != std::floor(value)) {
    return key + ": " + quoted(text) + " is not a whole number";
  }
  if (value < spec.min_value || value > spec.max_value) {
    std::string unit = spec.unit.empty() ? "" : " " + std::string(spec.unit);
    return key + ": " + shortest(value) + " is outside [" + shortest(spec.min_value) + ", " +
           shortest(spec.max_value) + "]" + unit;
  }
  edge_value = value;
  return std::nullopt;
}

std::string format_param_value(const ParamSpec& spec, double edge_value) {
  switch (spec.kind) {
    case ParamKind::kBoolean:
      return edge_value != 0.0 ? "true" : "false";
    case ParamKind::kChoice: {
      const auto index = static_cast<std::size_t>(edge_value);
      return index < spec.choices.size() ? std::string(spec.choices[index]) : "?";
    }
    case ParamKind::kInteger:
    case ParamKind::kReal:
      break;
  }
  return shortest(edge_value);
}

}  // namespace qbeam
