// libFuzzer: the daemon's config file (qbeamd serve --config, /etc/qbeam/qbeamd.json).
#include <cstddef>
#include <cstdint>
#include <string>

#include "commands/experiment.hpp"
#include "config/serve_config.hpp"
#include "qbeam/api/rest_server.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);  // NOLINT
  try {
    const nlohmann::json file = qbeam::api::parse_json_body(text, 32);
    qbeam::daemon::ServeOptions options;
    options.state_dir = "/nonexistent";  // never created: build_serve_config only reads
    const auto config = qbeam::daemon::build_serve_config(file, options);
    if (qbeam::validate(config.experiment)) {
      __builtin_trap();  // what is accepted must be valid
    }
  } catch (const qbeam::api::ApiError&) {
  } catch (const qbeam::daemon::UsageError& e) {
    if (std::string(e.what()).empty()) {
      __builtin_trap();
    }
  }
  return 0;
}
