#pragma once
/// @file The files an identification leaves, for `qbeamd identify` and the daemon's
/// identifications alike: identification.json (the API's result too), profile.json, the record
/// as CSV and its figure; and the checks both make of a record and a fit's start.

#include <cstddef>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/identification.hpp"

namespace qbeam::daemon {

/// The document identification.json holds (the API's result too): every parameter with its
/// sigma, start and, when the record came from a simulation, `truth` (its parameters);
/// the residuals; the profile. `rig_angle_limit_rad`: a rig's record, whose profile then holds
/// the rig's angle limit too (plant.angle_limit_deg).
nlohmann::json identification_json(const IdentRecord& record, const IdentificationResult& result,
                                   const std::optional<ExperimentConfig>& truth,
                                   double truth_offset_deg,
                                   std::optional<double> rig_angle_limit_rad = std::nullopt);
/// profile.json, identification.json, .csv (measured against simulated) and .svg in `dir`,
/// created if missing, each written atomically. Throws UsageError when `dir` cannot be made.
void write_identification(const std::filesystem::path& dir, const IdentRecord& record,
                          const IdentificationResult& result, const nlohmann::json& doc);
/// Why a rig's record is not one of even periods, as the fit assumes (a period started over two
/// periods late, or over 20 % of them late), or nullptr when it is.
const char* uneven_record(int late_periods, double worst_late_s, std::size_t periods,
                          double period_s);
/// A reading this near an end is taken as the ball at its stop.
inline constexpr double kEndStopMarginM = 0.01;
/// A rig's fit worse than this on the record's held-out quarter is not a model of the rig: from
/// mid-beam, records of the fake and the emulated Uno validate within 0.05-0.15 cm; a record
/// begun at the end stop, 1.46 cm.
inline constexpr double kWorstValidationRmsCm = 0.5;
/// Why a rig's record and its fit must not become a profile: readings at an end stop (whose
/// contact the model does not have), or a validation residual over kWorstValidationRmsCm.
/// Empty when neither.
std::string poor_fit(const nlohmann::json& doc, int end_stop_readings);
/// Where a fit of a simulated record starts: the declared defaults of the fitted parameters,
/// the configured ones of the rest (length, gravity, limits, the integration step).
BallBeamParams declared_fit_start(const BallBeamParams& configured);

}  // namespace qbeam::daemon
