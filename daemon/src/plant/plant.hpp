#pragma once
/// @file The plant the real-time loop drives (the simulation in sim_plant.hpp, the rig in
/// firmata/), why it faults, and its health as the other threads read it.

#include <array>
#include <cstdint>
#include <ctime>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <string_view>

#include "qbeam/core/simulated_rig.hpp"
#include "rt/loop_thread.hpp"

namespace qbeam::daemon {

struct Calibration;

/// Why the loop is in `safe`: an operator's E-stop, or what the plant reported.
enum class Fault : std::uint8_t {
  kNone,
  kEstop,
  kNoSample,     ///< no sensor report for too long
  kSerialError,  ///< a read or write failed
  kHangup,       ///< the port went away (cable pulled)
  kOutOfRange,   ///< the reading is off the calibrated beam
  kStuckSensor,  ///< the reading did not move while the beam tilted both ways
  kBoardReset,   ///< the board announced itself again: it rebooted and lost its setup
  kModeSafe,     ///< safe asked for as a mode (PUT /mode), not by the emergency stop
};
constexpr std::array<std::string_view, 9> kFaultNames{"none",         "estop",       "no_sample",
                                                      "serial_error", "hangup",      "out_of_range",
                                                      "stuck_sensor", "board_reset", "mode_safe"};

/// The state of a plant's link to the hardware (always up on the simulation).
enum class LinkState : std::uint8_t { kUp, kConnecting, kDown };
constexpr std::array<std::string_view, 3> kLinkStateNames{"up", "connecting", "down"};

/// Which plant the daemon drives.
enum class PlantKind : std::uint8_t { kSim, kFirmata };
constexpr std::array<std::string_view, 2> kPlantKindNames{"sim", "firmata"};

/// What the other threads need to know of a plant to decide and to count: typed, so that nobody
/// parses describe()'s JSON for it.
struct PlantHealth {
  LinkState link = LinkState::kUp;
  bool has_sample = true;   ///< a sensor report has arrived (since the link came up)
  std::string last_error;   ///< why the link is not up; empty when it is
  double sample_age_s = 0;  ///< age of the newest sensor report
  std::uint64_t samples = 0;
  std::uint64_t serial_errors = 0;
  std::uint64_t decode_errors = 0;
  std::uint64_t connects = 0;
};

/// What the loop reads and writes once a period. Implementations are equals: the simulated rig
/// in sim_plant.hpp, the Firmata rig over serial in firmata/firmata_plant.hpp.
class Plant {
 public:
  Plant() = default;
  Plant(const Plant&) = delete;
  Plant& operator=(const Plant&) = delete;
  Plant(Plant&&) = delete;
  Plant& operator=(Plant&&) = delete;
  virtual ~Plant() = default;

  /// The newest measurement. @note Must be real-time safe.
  virtual Measurement read() QBEAM_REQUIRES(rt::loop_thread) = 0;
  /// Commands the beam angle, rad. @note Must be real-time safe.
  virtual void write(double angle_rad) QBEAM_REQUIRES(rt::loop_thread) = 0;
  /// Whether the newest write() reached the plant whole (a rig: its servo message went out to the
  /// port, or the servo already held that command). @note Must be real-time safe.
  [[nodiscard]] virtual bool delivered() const QBEAM_REQUIRES(rt::loop_thread) { return true; }
  /// Places the ball for a trial start where the plant can (the simulation); false on a rig,
  /// where a trial starts wherever the ball is. @note Must be real-time safe.
  virtual bool place_ball(double /*position_m*/) QBEAM_REQUIRES(rt::loop_thread) { return false; }
  /// Restarts the plant's own random streams from `seed` (the simulation's sensor noise; a rig
  /// has none): a seeded session then meets the same noise each time. @note Must be real-time
  /// safe.
  virtual void reseed(std::uint64_t /*seed*/) QBEAM_REQUIRES(rt::loop_thread) {}
  /// The control period from the next read on (an identification runs at its own); a rig, read
  /// for its newest report, has nothing to change. @note Must be real-time safe.
  virtual void set_period(double /*period_s*/) QBEAM_REQUIRES(rt::loop_thread) {}
  [[nodiscard]] virtual PlantKind kind() const = 0;
  [[nodiscard]] std::string_view name() const {
    return kPlantKindNames[static_cast<std::size_t>(kind())];
  }
  /// The first fault since the last reset_fault(); the loop latches `safe` on it.
  /// @note Must be real-time safe.
  [[nodiscard]] virtual Fault fault() const QBEAM_REQUIRES(rt::loop_thread) { return Fault::kNone; }
  /// Whether the plant can be controlled now (a rig: linked and reporting).
  /// @note Must be real-time safe.
  [[nodiscard]] virtual bool ready() const QBEAM_REQUIRES(rt::loop_thread) { return true; }
  /// Clears the latched fault; false while its cause persists. @note Must be real-time safe.
  virtual bool reset_fault() QBEAM_REQUIRES(rt::loop_thread) { return true; }

  /// status.plant of the API. Any thread but the loop's.
  [[nodiscard]] virtual nlohmann::json describe() const QBEAM_EXCLUDES(rt::loop_thread) = 0;
  /// The link, the newest report and the counters. Any thread but the loop's.
  [[nodiscard]] virtual PlantHealth health() const QBEAM_EXCLUDES(rt::loop_thread) { return {}; }
  /// A new calibration (the rig's; the simulation has none). Any thread.
  virtual void set_calibration(const Calibration& /*calibration*/) {}
};

}  // namespace qbeam::daemon
