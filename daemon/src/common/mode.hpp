#pragma once
/// @file The control loop's modes, with their names as the API, the config and the logs spell
/// them: shared vocabulary of the loop, the configuration and the API.

#include <array>
#include <cstdint>
#include <span>
#include <string_view>

namespace qbeam::daemon {

/// kIdentify and kAgent come last: one is entered only by an identification (POST
/// /api/v1/identification), the other only by an agent's connection (docs/AGENTS.md); neither is
/// named by a configuration or PUT /mode.
enum class Mode : std::uint8_t {
  kIdle,
  kLearn,
  kTabular,
  kNetwork,
  kPid,
  kLqr,
  kManual,
  kSafe,
  kIdentify,
  kAgent
};
constexpr std::array<std::string_view, 10> kModeNames{
    "idle", "learn", "tabular", "network", "pid", "lqr", "manual", "safe", "identify", "agent"};
/// The modes a configuration key (serve.start_mode, ...) may name.
constexpr std::span<const std::string_view> choice_names(Mode) {
  return std::span<const std::string_view>(kModeNames).first(8);
}
constexpr std::string_view mode_name(Mode mode) {
  return kModeNames[static_cast<std::size_t>(mode)];
}

}  // namespace qbeam::daemon
