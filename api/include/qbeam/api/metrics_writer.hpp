#pragma once
/// @file The Prometheus text exposition format, version 0.0.4.

#include <cstdint>
#include <span>
#include <string>
#include <string_view>

namespace qbeam::api {

/// Writes metric families: one `# HELP` and `# TYPE` per family, then its samples.
class MetricsWriter {
 public:
  /// Starts a family; `type` is counter, gauge, histogram or untyped.
  void family(std::string_view name, std::string_view type, std::string_view help);
  /// One sample; `labels` is the inside of the braces (`code="200"`), empty for none.
  void sample(std::string_view name, std::string_view labels, double value);
  void counter(std::string_view name, std::string_view help, double value);
  void gauge(std::string_view name, std::string_view help, double value);
  /// A whole histogram family: cumulative counts per upper bound (seconds), then +Inf, _sum and
  /// _count.
  void histogram(std::string_view name, std::string_view help,
                 std::span<const double> upper_bounds_s, std::span<const std::uint64_t> cumulative,
                 std::uint64_t count, double sum_s);
  [[nodiscard]] const std::string& text() const { return text_; }

 private:
  std::string text_;
};

}  // namespace qbeam::api
