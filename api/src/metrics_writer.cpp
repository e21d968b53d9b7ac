#include "qbeam/api/metrics_writer.hpp"

#include <array>
#include <charconv>
#include <cmath>

namespace qbeam::api {
namespace {

/// A sample value as the format spells it: shortest round-trip decimal, +Inf, -Inf, NaN.
void append_value(std::string& out, double value) {
  if (std::isnan(value)) {
    out += "NaN";
  } else if (std::isinf(value)) {
    out += value > 0 ? "+Inf" : "-Inf";
  } else {
    std::array<char, 32> buffer{};
    const auto result = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
    out.append(buffer.data(), result.ptr);
  }
}

}  // namespace

void MetricsWriter::family(std::string_view name, std::string_view type, std::string_view help) {
  text_ += "# HELP ";
  text_ += name;
  text_ += ' ';
  for (const char c : help) {  // the format escapes backslash and newline in help text
    if (c == '\\') {
      text_ += "\\\\";
    } else if (c == '\n') {
      text_ += "\\n";
    } else {
      text_ += c;
    }
  }
  text_ += "\n# TYPE ";
  text_ += name;
  text_ += ' ';
  text_ += type;
  text_ += '\n';
}

void MetricsWriter::sample(std::string_view name, std::string_view labels, double value) {
  text_ += name;
  if (!labels.empty()) {
    text_ += '{';
    text_ += labels;
    text_ += '}';
  }
  text_ += ' ';
  append_value(text_, value);
  text_ += '\n';
}

void MetricsWriter::counter(std::string_view name, std::string_view help, double value) {
  family(name, "counter", help);
  sample(name, "", value);
}

void MetricsWriter::gauge(std::string_view name, std::string_view help, double value) {
  family(name, "gauge", help);
  sample(name, "", value);
}

void MetricsWriter::histogram(std::string_view name, std::string_view help,
                              std::span<const double> upper_bounds_s,
                              std::span<const std::uint64_t> cumulative, std::uint64_t count,
                              double sum_s) {
  family(name, "histogram", help);
  const std::string bucket = std::string(name) + "_bucket";
  for (std::size_t i = 0; i < upper_bounds_s.size() && i < cumulative.size(); ++i) {
    std::string label = "le=\"";
    append_value(label, upper_bounds_s[i]);
    label += '"';
    sample(bucket, label, static_cast<double>(cumulative[i]));
  }
  sample(bucket, "le=\"+Inf\"", static_cast<double>(count));
  sample(std::string(name) + "_sum", "", sum_s);
  sample(std::string(name) + "_count", "", static_cast<double>(count));
}

}  // namespace qbeam::api
