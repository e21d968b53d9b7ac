#pragma once
/// @file The supervisor's refusals as the API answers them.

#include "common/mode.hpp"
#include "common/text_format.hpp"
#include "qbeam/api/backend.hpp"
#include "supervisor/refusal.hpp"

namespace qbeam::daemon {

/// 503 for what passes (shutting down, a full queue, a stalled loop), 409 for the rest.
inline api::ApiError api_error(const Refused& refused) {
  const Refusal r = refused.reason();
  const int status =
      r == Refusal::kShuttingDown || r == Refusal::kBusy || r == Refusal::kLoopStalled ? 503 : 409;
  return {status, std::string(kRefusalCodes[static_cast<std::size_t>(r)]), refused.what()};
}

/// "idle, learn, …, safe": every mode, for error messages.
inline std::string mode_list() { return comma_list(choice_names(Mode{})); }

}  // namespace qbeam::daemon
