#include "loop/placement.hpp"

#include <algorithm>
#include <cmath>

namespace qbeam::daemon {
namespace {

/// A reading this close to either end is the ball at its end stop.
constexpr double kEndStopM = 0.01;

}  // namespace

void BallPlacement::begin(double target_m, bool by_person, std::uint64_t period) {
  status_ = PlacementStatus{};
  status_.target_m = target_m;
  continue_requested_ = false;
  if (by_person) {
    status_.state = PlacementState::kWaiting;
    since_ = period;
  } else {
    start_attempt(period);
  }
}

bool BallPlacement::continue_requested(std::uint64_t period) {
  if (status_.state == PlacementState::kWaiting) {
    continue_requested_ = true;  // the trial starts from the next observation
    return true;
  }
  if (status_.state == PlacementState::kPaused) {
    status_.attempt = 0;
    status_.levelled = false;
    start_attempt(period);
    return true;
  }
  return false;
}

void BallPlacement::start_attempt(std::uint64_t period) {
  ++status_.attempt;
  status_.state = PlacementState::kPlacing;
  since_ = period;
  rest_ = 0;
  status_.elapsed_s = 0.0;
  carrier_.reset();
  carrier_.set_setpoint(status_.target_m);
}

BallPlacement::Step BallPlacement::update(const Observation& obs, std::uint64_t period) {
  status_.elapsed_s = static_cast<double>(period - since_) * period_s_;
  switch (status_.state) {
    case PlacementState::kWaiting:
      return {0.0, continue_requested_};  // level, for the person's hand; their ball, where it is
    case PlacementState::kPaused:
      // Held near the start until continued, unless the baseline lets the ball reach an end
      // stop: then it does not hold this rig, and the beam is left level.
      if (beam_length_m_ > 0.0 &&
          (obs.position_m <= kEndStopM || obs.position_m >= beam_length_m_ - kEndStopM)) {
        status_.levelled = true;
      }
      if (status_.levelled) {
        return {0.0, false};
      }
      carrier_.set_setpoint(status_.target_m);  // a baseline's setpoint may have been set
      return {carrier_.update(obs, period_s_), false};
    case PlacementState::kNone:
      return {};
    case PlacementState::kPlacing:
      break;
  }
  carrier_.set_setpoint(status_.target_m);
  const double angle = carrier_.update(obs, period_s_);
  // At rest: every reading of the last learn.placement_rest_s within the tolerance of the start,
  // and their spread no more than the rest speed covers in that time plus the sensor's noise
  // (4σ). Neither a differenced reading (mostly noise at a short period) nor a model's velocity
  // (which friction holding the ball on a tilted beam biases) tells rest reliably.
  const double x = obs.position_m;
  if (std::abs(x - status_.target_m) > learn_.placement_tolerance_m) {
    rest_ = 0;
  } else {
    if (rest_ == 0) {
      rest_min_m_ = x;
      rest_max_m_ = x;
    }
    rest_min_m_ = std::min(rest_min_m_, x);
    rest_max_m_ = std::max(rest_max_m_, x);
    ++rest_;
    const double allowed_m =
        learn_.placement_rest_speed_m_s * learn_.placement_rest_s + 4.0 * sensor_noise_m_;
    if (rest_max_m_ - rest_min_m_ > allowed_m) {
      rest_ = 0;  // still moving: the next reading starts the window again
    }
  }
  const auto rest_periods =
      static_cast<std::uint64_t>(std::max(1LL, std::llround(learn_.placement_rest_s / period_s_)));
  if (rest_ >= rest_periods) {
    return {0.0, true};  // the beam is levelled now; the learner acts from the next period
  }
  if (status_.elapsed_s > learn_.placement_timeout_s) {
    if (status_.attempt < learn_.placement_attempts) {
      start_attempt(period);
    } else {
      status_.state = PlacementState::kPaused;
      since_ = period;
    }
  }
  return {angle, false};
}

}  // namespace qbeam::daemon
