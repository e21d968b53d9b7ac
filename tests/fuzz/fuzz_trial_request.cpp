// libFuzzer: the body of POST /api/v1/trials.
#include <cstddef>
#include <cstdint>
#include <string>

#include "api_backend/backend.hpp"
#include "qbeam/api/rest_server.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);  // NOLINT
  try {
    const nlohmann::json body = qbeam::api::parse_json_body(text, 32);
    const auto r = qbeam::daemon::parse_session_request(body);
    if (r.trials < 0 || r.max_iterations < 0 || r.settle_iterations < 0) {
      __builtin_trap();
    }
  } catch (const qbeam::api::ApiError& e) {
    if (e.status() != 400) {
      __builtin_trap();
    }
  }
  return 0;
}
