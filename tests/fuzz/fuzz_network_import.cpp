// libFuzzer: an uploaded network (PUT /api/v1/network, network.json at start).
#include <cstddef>
#include <cstdint>
#include <string>

#include "qbeam/api/json_codec.hpp"
#include "qbeam/api/rest_server.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);  // NOLINT
  try {
    const nlohmann::json j = qbeam::api::parse_json_body(text, 32);
    for (int inputs : {1, 2, 3}) {
      std::string error;
      if (auto net = qbeam::api::network_from_json(j, inputs, error)) {
        // What loads must round-trip and run.
        const auto again =
            qbeam::api::network_from_json(qbeam::api::network_to_json(*net), inputs, error);
        if (!again) {
          __builtin_trap();
        }
        const double x[3] = {0.1, 0.0, 0.0};  // NOLINT(cppcoreguidelines-avoid-c-arrays)
        (void)net->forward(std::span<const double>(x, static_cast<std::size_t>(inputs)));
      } else if (error.empty()) {
        __builtin_trap();  // a refusal must say why
      }
    }
  } catch (const qbeam::api::ApiError&) {
  }
  return 0;
}
