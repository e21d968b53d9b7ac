#pragma once
/// @file What every controller sees and the interface they share.

#include "qbeam/core/params.hpp"
#include "qbeam/core/simulated_rig.hpp"

namespace qbeam {

/// The estimated state a controller acts on, SI.
struct Observation {
  double time_s = 0.0;
  double position_m = 0.0;
  double velocity_m_s = 0.0;
};

// clang-format off
#define QBEAM_ESTIMATOR_PARAMS(X) \
  X(double, velocity_filter_s, "velocity_filter_s", "s", 1.0, 0.05, 0.0, 10.0, \
    "Time constant of the first-order filter on the finite-difference velocity; 0 = unfiltered.")
// clang-format on

struct EstimatorParams {
  QBEAM_ESTIMATOR_PARAMS(QBEAM_PARAM_MEMBER)
};

/// Position as measured; velocity as the filtered finite difference of successive readings.
/// @note update() is real-time safe.
class StateEstimator {
 public:
  explicit StateEstimator(const EstimatorParams& params) : params_(params) {}
  void reset() { primed_ = false; }
  Observation update(const Measurement& measurement);

 private:
  EstimatorParams params_;
  Observation last_;
  bool primed_ = false;
};

/// A control law: observation in, commanded beam angle out.
class Controller {
 public:
  Controller() = default;
  Controller(const Controller&) = default;
  Controller& operator=(const Controller&) = default;
  Controller(Controller&&) = default;
  Controller& operator=(Controller&&) = default;
  virtual ~Controller() = default;

  /// Returns the commanded beam angle in rad for an observation `dt_s` after the previous one.
  /// @note Implementations must be real-time safe.
  virtual double update(const Observation& observation, double dt_s) = 0;
  /// Forgets internal state (integrators, filters) before a new run.
  virtual void reset() {}
};

}  // namespace qbeam
