// libFuzzer: every JSON request body goes through this parser first (depth cap 32).
#include <cstddef>
#include <cstdint>
#include <string>

#include "qbeam/api/rest_server.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);  // NOLINT
  try {
    const nlohmann::json j = qbeam::api::parse_json_body(text, 32);
    (void)j.dump();  // what parsed can be copied and dumped without deep recursion
  } catch (const qbeam::api::ApiError& e) {
    if (e.status() != 400) {
      __builtin_trap();
    }
  }
  return 0;
}
