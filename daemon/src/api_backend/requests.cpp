#include "api_backend/requests.hpp"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>

#include "api_backend/api_errors.hpp"
#include "common/text_format.hpp"
#include "qbeam/api/backend.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/identification.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {

using api::ApiError;
using nlohmann::json;

void only_keys(const json& body, std::initializer_list<std::string_view> allowed) {
  if (!body.is_object()) {
    throw ApiError(400, "invalid_body", "the body must be a JSON object");
  }
  for (const auto& [key, value] : body.items()) {
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      throw ApiError(400, "unknown_field",
                     key + ": not a field of this request (fields: " + comma_list(allowed) + ")");
    }
  }
}

std::int64_t int_field(const json& body, const char* key, std::int64_t fallback, std::int64_t lo,
                       std::int64_t hi) {
  if (!body.contains(key)) {
    return fallback;
  }
  const json& v = body.at(key);
  if (!v.is_number_integer() || v.get<std::int64_t>() < lo || v.get<std::int64_t>() > hi) {
    throw ApiError(400, "invalid_field",
                   std::string(key) + ": expected a whole number from " + std::to_string(lo) +
                       " to " + std::to_string(hi));
  }
  return v.get<std::int64_t>();
}

double number_field(const json& body, const char* key, double lo, double hi) {
  const json& v = body.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < lo ||
      v.get<double>() > hi) {
    throw ApiError(
        400, "invalid_field",
        std::string(key) + ": expected a number from " + shortest(lo) + " to " + shortest(hi));
  }
  return v.get<double>();
}

namespace {

/// A true/false field, `fallback` when absent; `hint` says what the value other than the
/// fallback does.
bool bool_field(const json& body, const char* key, bool fallback, const char* hint) {
  if (!body.contains(key)) {
    return fallback;
  }
  if (!body.at(key).is_boolean()) {
    throw ApiError(400, "invalid_field",
                   std::string(key) + ": expected true or false (" + hint + ")");
  }
  return body.at(key).get<bool>();
}

}  // namespace

SessionRequest parse_session_request(const json& request) {
  only_keys(request, {"trials", "max_iterations", "settle_iterations", "seed", "save"});
  SessionRequest r;
  r.trials = static_cast<int>(int_field(request, "trials", 0, 1, 1'000'000));
  r.max_iterations = static_cast<int>(int_field(request, "max_iterations", 0, 1, 10'000'000));
  r.settle_iterations = static_cast<int>(int_field(request, "settle_iterations", 0, 1, 1'000'000));
  r.seed = static_cast<std::uint64_t>(int_field(request, "seed", 0, 1, INT64_MAX));
  r.save = bool_field(request, "save", true, "false: learn although nothing can be saved");
  return r;
}

ModeRequest parse_mode_request(const json& request, const BallBeamParams& plant) {
  only_keys(request, {"mode", "setpoint_cm", "angle_deg", "stop_learning", "accept_failed_gate"});
  if (!request.contains("mode") || !request.at("mode").is_string()) {
    throw ApiError(400, "invalid_field", "mode: required, one of " + mode_list());
  }
  const std::string name = request.at("mode").get<std::string>();
  const auto* const it = std::find(kModeNames.begin(), kModeNames.end(), name);
  if (it == kModeNames.end()) {
    throw ApiError(400, "invalid_field", "mode: '" + name + "' is not one of " + mode_list());
  }
  ModeRequest r;
  r.mode = static_cast<Mode>(it - kModeNames.begin());
  if (r.mode == Mode::kIdentify) {
    throw ApiError(400, "invalid_field",
                   "mode: identify is entered by POST /api/v1/identification, not PUT /mode");
  }
  if (r.mode == Mode::kAgent) {
    throw ApiError(400, "invalid_field",
                   "mode: agent is entered by an agent's connection on the agent socket "
                   "(docs/AGENTS.md), not PUT /mode");
  }
  if (request.contains("setpoint_cm")) {
    if (r.mode != Mode::kPid && r.mode != Mode::kLqr) {
      throw ApiError(400, "invalid_field",
                     "setpoint_cm: only for pid and lqr; the learned controllers hold the "
                     "setpoint they learned (learn.setpoint_cm)");
    }
    r.setpoint_cm = number_field(request, "setpoint_cm", 0.0, plant.beam_length_m * kCmPerM);
  }
  if (request.contains("angle_deg")) {
    if (r.mode != Mode::kManual) {
      throw ApiError(400, "invalid_field", "angle_deg: only for manual");
    }
    const double limit_deg = plant.angle_limit_rad * kDegPerRad;
    r.angle_deg = number_field(request, "angle_deg", -limit_deg, limit_deg);
  }
  r.stop_learning = bool_field(request, "stop_learning", false, "true: end the running session");
  r.accept_failed_gate = bool_field(request, "accept_failed_gate", false,
                                    "true: drive with a controller that failed the gate");
  return r;
}

CommissionRequest parse_commission_request(const json& request) {
  only_keys(request, {"seed", "duration_s", "attempts", "preset", "hold_s", "stop_learning"});
  CommissionRequest r;
  r.stop_learning =
      bool_field(request, "stop_learning", false, "true: end the running learning session first");
  if (request.contains("seed")) {
    r.seed = int_field(request, "seed", 0, 1, INT64_MAX);
  }
  if (request.contains("duration_s")) {
    r.duration_s = number_field(request, "duration_s", kShortestRecordS, kLongestRecordS);
  }
  r.attempts = static_cast<int>(int_field(request, "attempts", r.attempts, 1, 10));
  if (request.contains("hold_s")) {
    r.hold_s = number_field(request, "hold_s", 5.0, 3600.0);
  }
  if (request.contains("preset")) {
    const json& preset = request.at("preset");
    if (!preset.is_string() || find_preset(preset.get<std::string>()) == nullptr) {
      throw ApiError(400, "invalid_field",
                     "preset: expected the name of a preset (qbeamd params), got " + preset.dump());
    }
    r.preset = preset.get<std::string>();
  }
  return r;
}

}  // namespace qbeam::daemon
