#pragma once
/// @file Why the supervisor refuses a request, as a type: the API maps each reason to its HTTP
/// status and code (api_backend/), housekeeping decides on the reason itself.

#include <array>
#include <cstdint>
#include <string>
#include <string_view>

#include "common/error.hpp"

namespace qbeam::daemon {

enum class Refusal : std::uint8_t {
  kLearning,          ///< a session runs (or is about to)
  kNotLearning,       ///< nothing to stop
  kFaultLatched,      ///< the loop is in safe
  kPlantNotReady,     ///< the rig's link is not up, or no report yet
  kStateUnwritable,   ///< what would be learned could not be saved
  kShuttingDown,      ///< the daemon is stopping; the beam is level
  kBusy,              ///< the loop's command queue is full
  kRejected,          ///< the loop refused the command
  kLoopStalled,       ///< the loop did not take the command in time
  kIdentifying,       ///< an identification records or fits
  kNotIdentifying,    ///< nothing to stop
  kCommissioning,     ///< the rig is handed over to a commissioning
  kNotCommissioning,  ///< nothing to stop
  kNotARig,           ///< the simulated plant has no rig to commission
};
/// The API's error codes, in Refusal's order.
constexpr std::array<std::string_view, 14> kRefusalCodes{
    "learning",        "not_learning",  "fault_latched",     "plant_not_ready", "state_unwritable",
    "shutting_down",   "busy",          "rejected",          "loop_stalled",    "identifying",
    "not_identifying", "commissioning", "not_commissioning", "not_a_rig"};

class Refused : public Error {
 public:
  Refused(Refusal reason, const std::string& message) : Error(message, 1), reason_(reason) {}
  [[nodiscard]] Refusal reason() const { return reason_; }

 private:
  Refusal reason_;
};

}  // namespace qbeam::daemon
