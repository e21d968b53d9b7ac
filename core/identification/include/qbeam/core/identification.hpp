#pragma once
/// @file System identification (docs/MODEL.md, "Identification"): a safe excitation — the LQR
/// keeps the ball near the middle while a pseudo-random sequence of angle steps is added to its
/// command — and a nonlinear least-squares fit of the plant model's parameters to what it
/// recorded: the beam's level offset, the servo's lag and rate limit, the viscous, rolling and
/// breakaway friction, the transport delay, and the sensor's noise.

#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "qbeam/core/ball_beam_model.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/random.hpp"
#include "qbeam/core/sensor_model.hpp"
#include "qbeam/core/simulated_rig.hpp"

namespace qbeam {

/// The shortest record the fit takes with the default IdentifyOptions: eight pieces of a second
/// to fit, and a quarter of the record (at least one piece) to validate.
inline constexpr double kShortestRecordS = 12.0;
/// The longest the commands and the API record.
inline constexpr double kLongestRecordS = 3600.0;

struct ExcitationParams {
  double duration_s = 60.0;
  double period_s = 0.02;
  double amplitude_rad = 10.0 * kRadPerDeg;  ///< each step adds ± this to the LQR's angle
  double hold_min_s = 0.1;                   ///< a step lasts a uniform time in [min, max]
  double hold_max_s = 0.4;
  /// Farther than this from the middle the steps pause and the LQR alone brings the ball back.
  double excursion_m = 0.12;
  std::uint64_t seed = 1;
  /// Before the record, on a rig: the LQR alone brings the ball to the middle, and the record
  /// starts once every reading of the last centre_rest_s lay within centre_tolerance_m of it. A
  /// ball left at an end stop (where calibration leaves it) would otherwise start the record
  /// there, and the fit would take the stop's contact for friction.
  double centre_tolerance_m = 0.01;
  double centre_rest_s = 1.0;
  double centre_timeout_s = 30.0;
  /// A ball at rest (its readings within the tolerance's width) for centre_rest_s, but not all of
  /// them within the tolerance of the middle (a linkage whose ratio the
  /// calibration overstates, so that the beam turns a fraction of what the LQR commands, and the
  /// stiction holds the ball): the LQR's angle is scaled up by this much, again each time, up
  /// to centre_max_boost; the scale stays for the record.
  double centre_boost = 1.5;
  double centre_max_boost = 6.0;
};

/// What an excitation recorded, one row per period: the reading at the start of period k and the
/// angle commanded for it (held until period k + 1).
struct IdentRecord {
  double period_s = 0.0;
  std::vector<double> position_m;
  std::vector<double> command_rad;
};

/// The excitation as a controller: the LQR designed on the nominal model, to the middle of the
/// beam, plus the step sequence. @note command() is real-time safe.
class Excitation {
 public:
  Excitation(const ExcitationParams& params, const BallBeamParams& nominal,
             const SensorParams& sensor);
  /// The angle to command for the period whose reading is `measurement`.
  double command(const Measurement& measurement);
  [[nodiscard]] int periods() const;
  /// Before the record: the LQR's angle alone, towards the middle; centred() once the ball has
  /// rested there (ExcitationParams::centre_*).
  double centre(const Measurement& measurement);
  [[nodiscard]] bool centred() const;
  /// The periods centre() may take before the rig is given up on.
  [[nodiscard]] int centre_timeout_periods() const;
  /// How much centre() scaled the LQR's angle up (1: not at all).
  [[nodiscard]] double boost() const { return boost_; }

 private:
  ExcitationParams params_;
  LqrController lqr_;
  StateEstimator estimator_;
  Rng random_;
  double middle_m_;
  double limit_rad_;
  double step_rad_ = 0.0;
  double step_left_s_ = 0.0;
  int rested_periods_ = 0;  ///< centre(): consecutive readings within the tolerance
  // centre()'s stall window: the readings' range over centre_rest_s.
  int window_periods_ = 0;
  double window_min_m_ = 0.0;
  double window_max_m_ = 0.0;
  bool window_all_near_ = false;
  double boost_ = 1.0;
};

/// Records an excitation on the simulated rig `truth`. The rig's beam turns `command_gain`
/// times the angle commanded, plus `level_offset_rad` (a miscalibrated rig: a linkage ratio off
/// by the factor 1/command_gain, a beam that is not level at a commanded 0).
IdentRecord record_excitation(const ExcitationParams& params, const BallBeamParams& truth,
                              const SensorParams& sensor, double level_offset_rad,
                              std::uint64_t seed, double command_gain = 1.0);

struct IdentifyOptions {
  double segment_s = 1.0;             ///< the record is fitted in pieces this long
  double validation_fraction = 0.25;  ///< the record's end, not fitted: predicted and compared
  double validation_lead_s = 0.2;     ///< of each validation piece: its start state is fitted
  int max_iterations = 40;            ///< Levenberg–Marquardt
  double initial_offset_rad = 0.0;    ///< where the level offset's fit starts
  double initial_delay_s = 0.0;       ///< where the transport delay's fit starts
  /// Also fit the command's gain: how far the beam turns per radian commanded (the calibration's
  /// linkage ratio over the rig's, eq. I1 of docs/MODEL.md); held at 1 when false.
  bool fit_gain = false;
  double initial_gain = 1.0;  ///< where the gain's fit starts
  /// Asked before every iteration: true ends the fit with IdentificationCancelled (a daemon
  /// shutting down).
  std::function<bool()> cancelled;
};

/// What identify() throws when IdentifyOptions::cancelled said so.
class IdentificationCancelled : public std::runtime_error {
 public:
  IdentificationCancelled() : std::runtime_error("the fit was cancelled") {}
};

/// One fitted parameter, in the units of its configuration key.
struct IdentifiedParameter {
  std::string key;  ///< "plant.viscous_friction_per_s", "level_offset_deg", ...
  std::string unit;
  double value = 0.0;
  double sigma = 0.0;    ///< one standard deviation, from the fit's curvature
  bool excited = true;   ///< false: the record never exercised it; the initial value is kept
  double initial = 0.0;  ///< where the fit started
};

struct IdentificationResult {
  BallBeamParams plant;           ///< the initial parameters with the fitted ones replaced
  double noise_m = 0.0;           ///< the sensor's noise: the fit's residual
  double level_offset_rad = 0.0;  ///< the beam's angle when level is commanded
  /// The beam's turn per radian commanded (IdentifyOptions::fit_gain; else 1): with the
  /// calibration's linkage ratio R the rig's is R / command_gain.
  double command_gain = 1.0;
  /// The transport delay from a command in the record to the reading it shows in: the servo's
  /// pipeline and the sensor's together (a profile holds it as sensor.delay_s).
  double delay_s = 0.0;
  /// How much the delay lowered the residual's sum of squares, in units of the noise variance;
  /// the delay is fitted (excited) when it is over 10.83, else held at where it started.
  double delay_statistic = 0.0;
  std::vector<IdentifiedParameter> parameters;
  double fit_rms_m = 0.0;         ///< over the fitted rows
  double validation_rms_m = 0.0;  ///< predicted from each validation piece's start state
  double initial_rms_m = 0.0;     ///< the fitted rows under the initial parameters
  int iterations = 0;
  std::size_t validation_start = 0;  ///< the first row not fitted
  std::vector<double> simulated_m;   ///< per row: the model with the fitted parameters
};

/// Fits the model to `record`, starting from `initial`. Throws std::invalid_argument naming
/// what is wrong with a record too short or inconsistent to fit.
IdentificationResult identify(const IdentRecord& record, const BallBeamParams& initial,
                              const IdentifyOptions& options = {});

}  // namespace qbeam
