#pragma once
/// @file Request bodies parsed and checked into typed requests, before any handler decides
/// anything: a body that is not an object, an unknown field, a field of the wrong type or out
/// of range throws api::ApiError 400 naming the field. The handlers in backend.cpp then hold
/// only policy (what the loop, the session and the gate allow now).

#include <cstdint>
#include <initializer_list>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string_view>

#include "common/mode.hpp"
#include "qbeam/core/ball_beam_model.hpp"
#include "supervisor/commissioning.hpp"
#include "supervisor/learning_sessions.hpp"

namespace qbeam::daemon {

/// The request object must hold only `allowed` keys.
void only_keys(const nlohmann::json& body, std::initializer_list<std::string_view> allowed);
/// A whole number field in [lo, hi], or `fallback` when absent.
std::int64_t int_field(const nlohmann::json& body, const char* key, std::int64_t fallback,
                       std::int64_t lo, std::int64_t hi);
/// A finite number field in [lo, hi]; the field must be present.
double number_field(const nlohmann::json& body, const char* key, double lo, double hi);

/// The body of POST /api/v1/trials.
SessionRequest parse_session_request(const nlohmann::json& request);

/// The body of PUT /api/v1/mode, in the API's units (the answer repeats them as sent). `plant`
/// bounds the setpoint (the beam) and the manual angle (its limit).
struct ModeRequest {
  Mode mode = Mode::kIdle;
  std::optional<double> setpoint_cm;  ///< pid and lqr only
  std::optional<double> angle_deg;    ///< manual only
  bool stop_learning = false;         ///< end a running session to switch
  bool accept_failed_gate = false;    ///< drive with a controller that failed the gate
};
ModeRequest parse_mode_request(const nlohmann::json& request, const BallBeamParams& plant);

/// The body of POST /api/v1/commissioning: `qbeamd commission`'s options, with its bounds; an
/// empty body asks for its defaults.
CommissionRequest parse_commission_request(const nlohmann::json& request);

}  // namespace qbeam::daemon
