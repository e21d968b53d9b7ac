#pragma once
/// @file One identification's excitation as the loop runs it (POST /api/v1/identification): the
/// core's Excitation and a record sized for every period at construction, so that the loop's
/// periods only write into it. Built off the loop, carried in by cmd::StartIdentification and
/// handed back on the retired ring when it ends, with how it ended.

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "common/mode.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/identification.hpp"

namespace qbeam::daemon {

enum class IdentificationEnd : std::uint8_t {
  kRunning,
  kCompleted,  ///< every period recorded
  kStopped,    ///< a stop, a mode or an e-stop ended it first
  kFaulted,    ///< the plant faulted
  kRefused,    ///< the loop did not start it (learning, safe, the plant not ready, one running)
};
inline constexpr std::array<std::string_view, 5> kIdentificationEndNames{
    "running", "completed", "stopped", "faulted", "refused"};

class IdentificationRun {
 public:
  IdentificationRun(const ExcitationParams& params, const BallBeamParams& nominal,
                    const SensorParams& sensor)
      : params_(params),
        excitation_(params, nominal, sensor),
        // Value-initialised here, off the loop: every page is touched before the loop writes.
        position_m_(static_cast<std::size_t>(std::max(excitation_.periods(), 0))),
        command_rad_(position_m_.size()) {}

  // --- the loop's thread, between start and end ---
  /// Records the period's reading and returns the angle to command for it. @note Real-time safe.
  double step(const Measurement& measurement, std::int64_t wakeup_late_ns) {
    const double command_rad = excitation_.command(measurement);
    position_m_[rows_] = measurement.position_m;
    command_rad_[rows_] = command_rad;
    ++rows_;
    const auto period_ns = static_cast<std::int64_t>(params_.period_s * 1e9);
    late_periods_ += wakeup_late_ns * 10 > period_ns ? 1 : 0;
    worst_late_s_ = std::max(worst_late_s_, static_cast<double>(wakeup_late_ns) * 1e-9);
    return command_rad;
  }
  [[nodiscard]] bool full() const { return rows_ >= position_m_.size(); }
  /// `resumed`: the mode the loop went back to; none when a mode, an e-stop or a fault ended it
  /// (that mode, or safe, follows).
  void end(IdentificationEnd how, Fault fault, std::optional<Mode> resumed = std::nullopt) {
    end_ = how;
    fault_ = fault;
    resumed_ = resumed;
  }

  // --- any thread, once the loop handed it back ---
  [[nodiscard]] const ExcitationParams& params() const { return params_; }
  [[nodiscard]] int periods() const { return static_cast<int>(position_m_.size()); }
  [[nodiscard]] std::size_t rows() const { return rows_; }
  [[nodiscard]] IdentificationEnd how_ended() const { return end_; }
  [[nodiscard]] Fault fault() const { return fault_; }
  /// The mode the loop went back to after a stop or a completed record.
  [[nodiscard]] std::optional<Mode> resumed() const { return resumed_; }
  /// Periods that started over a tenth of a period late, and the latest start (the rig's loop).
  [[nodiscard]] int late_periods() const { return late_periods_; }
  [[nodiscard]] double worst_late_s() const { return worst_late_s_; }
  /// The rows recorded, as the fit takes them.
  [[nodiscard]] IdentRecord record() const {
    IdentRecord out;
    out.period_s = params_.period_s;
    out.position_m.assign(position_m_.begin(),
                          position_m_.begin() + static_cast<std::ptrdiff_t>(rows_));
    out.command_rad.assign(command_rad_.begin(),
                           command_rad_.begin() + static_cast<std::ptrdiff_t>(rows_));
    return out;
  }

 private:
  ExcitationParams params_;
  Excitation excitation_;
  std::vector<double> position_m_;
  std::vector<double> command_rad_;
  std::size_t rows_ = 0;
  int late_periods_ = 0;
  double worst_late_s_ = 0.0;
  IdentificationEnd end_ = IdentificationEnd::kRunning;
  Fault fault_ = Fault::kNone;
  std::optional<Mode> resumed_;
};

}  // namespace qbeam::daemon
