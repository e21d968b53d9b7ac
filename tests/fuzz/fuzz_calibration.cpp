// libFuzzer: an uploaded calibration (PUT /api/v1/calibration, calibration.json at start). What
// is accepted maps every reading to a finite position and every angle to a servo command.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "plant/firmata/calibration.hpp"
#include "qbeam/api/backend.hpp"
#include "qbeam/api/rest_server.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);  // NOLINT
  try {
    const nlohmann::json j = qbeam::api::parse_json_body(text, 32);
    const auto c = qbeam::daemon::calibration_from_json(j, 0.40, 20.0 * M_PI / 180.0);
    for (double adc = 0.0; adc <= 1023.0; adc += 31.0) {
      if (!std::isfinite(c.position_m(adc))) {
        __builtin_trap();
      }
    }
    for (double deg = -20.0; deg <= 20.0; deg += 5.0) {
      const double servo = c.servo_deg(deg * M_PI / 180.0);
      const int wire = c.servo_wire_value(servo);
      if (!(servo >= 0.0 && servo <= 180.0) || wire < 0 || wire >= 1 << 14) {
        __builtin_trap();
      }
    }
  } catch (const qbeam::api::ApiError&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
