#pragma once
// What a 60 s record of the fake board, taken through the serial path at 20 ms and fitted, must
// come close to: the figures `qbeamd identify --serial` (identify_rig_test.cpp) and the daemon's
// POST /identification (identification_api_test.cpp) are both held to. They depend on the
// board's thread and the recorder's keeping time, so each is a timing bound.

#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "support/timing_judge.hpp"

namespace qbeam::test {

/// The parameter rows of an identification document (identification.json, or the API's result),
/// by key.
inline std::map<std::string, nlohmann::json> rows_by_key(const nlohmann::json& identification) {
  std::map<std::string, nlohmann::json> rows;
  for (const auto& p : identification.at("parameters")) {
    rows[p.at("key").get<std::string>()] = p;
  }
  return rows;
}

/// How close the figures the serial path's timing leaves alone must come, as fractions of the
/// board's.
struct FitTolerance {
  double viscous = 0.1;
  double lag = 0.1;
};

/// A board with viscous friction 2 1/s, a servo lag of 0.07 s and a rate of 200 °/s, sensor noise
/// 0.1 cm (the tests' rig): what the serial path's timing leaves alone within `tolerance`, the
/// rest to what tells a rig apart.
inline void judge_fake_board_fit(TimingJudge& timing, const nlohmann::json& identification,
                                 FitTolerance tolerance = {}) {
  const auto rows = rows_by_key(identification);
  auto fitted = [&](const std::string& key) { return rows.at(key).at("value").get<double>(); };
  // In the runs of docs/MODEL.md, "Identification": viscous 1.93-2.07 1/s.
  timing.expect_within("viscous friction", fitted("plant.viscous_friction_per_s"), 2.0,
                       2.0 * tolerance.viscous);
  // The servo's lag and the path's transport delay make the same phase lag, and the fit splits
  // it between them by how late the path delivered the reports (at 0.3192 s with the reads on
  // the link thread: τ 0.0620 s and a delay of 8.1 ms; before, 0.0667 s and 3.8 ms). Held are
  // their sum, near the board's lag, and a delay within a period.
  const double delay_s = rows.count("sensor.delay_s") == 1 ? fitted("sensor.delay_s") : 0.0;
  timing.expect_within("servo lag + delay", fitted("plant.servo_time_constant_s") + delay_s, 0.07,
                       0.07 * tolerance.lag);
  timing.expect(delay_s < 0.02, "delay " + std::to_string(delay_s) + " s < 0.02");
  // The rate limit and the noise vary more from run to run with when the board's thread and the
  // recorder's ran (177.6-200.1 deg/s, 0.100-0.151 cm). The rolling and breakaway friction are not
  // held: through the serial path they came out within 10 % in 8 of 12 runs, and once, beside a
  // build, the stiction was all but lost (docs/MODEL.md); the simulator's fit holds them
  // (identification_test.cpp).
  timing.expect_within("servo rate", fitted("plant.servo_rate_limit_deg_s"), 200.0, 30.0);
  timing.expect(fitted("sensor.noise_cm") < 0.2,
                "noise " + std::to_string(fitted("sensor.noise_cm")) + " cm < 0.2");
  // What the fit did not see predicts what it did not fit.
  const double validation_cm = identification.at("validation_rms_cm").get<double>();
  timing.expect(validation_cm < 0.45,
                "validation " + std::to_string(validation_cm) + " cm rms < 0.45");
}

}  // namespace qbeam::test
