#pragma once
/// @file Bringing the ball to a trial's start on a rig (learn.placement): the baseline carries it
/// there and waits for it to rest, in attempts, then pauses; or a person places it and says so.
/// The loop's thread alone; real-time safe (no allocation, no lock, no wait).

#include <array>
#include <cstdint>
#include <string_view>

#include "qbeam/core/learning_params.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "rt/loop_thread.hpp"

namespace qbeam::daemon {

/// Where the ball's placement before a trial stands (learn.placement).
enum class PlacementState : std::uint8_t {
  kNone,     ///< no placement under way (a trial runs, or the plant placed the ball itself)
  kPlacing,  ///< the baseline carries the ball to the start and waits for it to rest
  kWaiting,  ///< a person is asked to put the ball at the start and continue
  kPaused,   ///< every attempt timed out: the baseline holds the ball; continue tries again
};
inline constexpr std::array<std::string_view, 4> kPlacementStateNames{
    "none", "placing", "waiting_for_person", "paused"};

/// What the status shows of a placement.
struct PlacementStatus {
  PlacementState state = PlacementState::kNone;
  std::int32_t attempt = 0;  ///< 1-based, of learn.placement_attempts
  double target_m = 0.0;     ///< the start being placed
  double elapsed_s = 0.0;    ///< of this attempt (or of the wait)
  /// Paused, and the baseline let the ball reach an end stop: it does not hold this rig, so the
  /// beam is held level until continued.
  bool levelled = false;
};

/// One trial's placement at a time. `carrier` is the loop's LQR, which the placement steers with
/// while it places and holds the ball (its setpoint is the start's then; the loop sets it back).
class BallPlacement {
 public:
  /// `beam_length_m`: where the far end stop is (0: none is watched for).
  BallPlacement(const LearningParams& learn, double sensor_noise_m, double period_s,
                LqrController& carrier, double beam_length_m = 0.0)
      : learn_(learn),
        sensor_noise_m_(sensor_noise_m),
        period_s_(period_s),
        beam_length_m_(beam_length_m),
        carrier_(carrier) {}

  [[nodiscard]] const PlacementStatus& status() const { return status_; }
  [[nodiscard]] PlacementState state() const { return status_.state; }

  /// A trial's start at `target_m`, placed by a person (waiting) or by the baseline (attempt 1).
  /// `period` is the loop's period count now.
  void begin(double target_m, bool by_person, std::uint64_t period) QBEAM_REQUIRES(rt::loop_thread);
  /// The plant placed the ball at `target_m` itself (the simulation): nothing to steer.
  void placed_by_plant(double target_m) QBEAM_REQUIRES(rt::loop_thread) {
    status_ = PlacementStatus{};
    status_.target_m = target_m;
    continue_requested_ = false;
  }
  /// POST /trials/continue: a waiting placement starts its trial from the next observation; a
  /// paused one tries again from attempt 1. False when there is nothing to continue.
  bool continue_requested(std::uint64_t period) QBEAM_REQUIRES(rt::loop_thread);
  /// No placement any more: its trial started, or the session or the mode ended it.
  void end() QBEAM_REQUIRES(rt::loop_thread) {
    status_.state = PlacementState::kNone;
    continue_requested_ = false;
  }

  struct Step {
    double angle_rad = 0.0;
    bool placed = false;  ///< the ball is at the start (at rest, or the person said so)
  };
  /// One period of placement on `obs`. Placement periods are not learning periods.
  Step update(const Observation& obs, std::uint64_t period) QBEAM_REQUIRES(rt::loop_thread);

 private:
  void start_attempt(std::uint64_t period) QBEAM_REQUIRES(rt::loop_thread);

  const LearningParams& learn_;
  const double sensor_noise_m_;
  const double period_s_;
  const double beam_length_m_;
  LqrController& carrier_;
  PlacementStatus status_;
  std::uint64_t since_ = 0;  ///< the period the current attempt (or wait) began
  std::uint64_t rest_ = 0;   ///< periods in a row at the start and at rest
  double rest_min_m_ = 0.0;  ///< the readings' spread over the rest window
  double rest_max_m_ = 0.0;
  bool continue_requested_ = false;  ///< the person's ball is in place
};

}  // namespace qbeam::daemon
