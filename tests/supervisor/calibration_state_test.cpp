// The calibration the daemon serves: a replacement worked out from one calibration (a rig's
// identification, which corrects the linkage its record showed) never lands on another that was
// put in between.
#include "supervisor/calibration_state.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "qbeam/core/units.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

/// A plant that remembers the calibration it was handed.
class RecordingPlant final : public Plant {
 public:
  Measurement read() QBEAM_REQUIRES(rt::loop_thread) override { return {}; }
  void write(double /*angle_rad*/) QBEAM_REQUIRES(rt::loop_thread) override {}
  [[nodiscard]] PlantKind kind() const override { return PlantKind::kFirmata; }
  [[nodiscard]] nlohmann::json describe() const QBEAM_EXCLUDES(rt::loop_thread) override {
    return nlohmann::json::object();
  }
  void set_calibration(const Calibration& calibration) override {
    handed = calibration;
    ++calls;
  }
  Calibration handed;
  int calls = 0;
};

Calibration with_ratio(double deg_per_beam_deg) {
  Calibration c = default_calibration(0.4);
  c.servo_deg_per_beam_deg = deg_per_beam_deg;
  return c;
}

double saved_ratio(const std::filesystem::path& file) {
  return load_calibration(file, 0.4, 20.0 * kRadPerDeg)->servo_deg_per_beam_deg;
}

class CalibrationStateTest : public test::TempDirTest {};

TEST_F(CalibrationStateTest, AReplacementFromAnOlderCalibrationChangesNothing) {
  CalibrationState state;
  RecordingPlant plant;
  const auto file = dir_ / "calibration.json";
  const auto kept = dir_ / "calibration.before.json";
  state.set(with_ratio(1.0), false);
  const CalibrationState::Versioned recorded = state.versioned();  // a record starts

  // Someone puts another calibration while the record is fitted.
  state.replace(with_ratio(3.0), file, plant);
  EXPECT_NE(state.versioned().version, recorded.version);

  // The correction the fit worked out from the 1:1 one is refused, and nothing moves.
  EXPECT_FALSE(state.replace_unchanged_since(recorded.version, with_ratio(2.0), file, kept, plant));
  EXPECT_DOUBLE_EQ(state.get().first.servo_deg_per_beam_deg, 3.0);
  EXPECT_DOUBLE_EQ(saved_ratio(file), 3.0);
  EXPECT_DOUBLE_EQ(plant.handed.servo_deg_per_beam_deg, 3.0);
  EXPECT_EQ(plant.calls, 1);
  EXPECT_FALSE(std::filesystem::exists(kept));

  // From the calibration in use, it replaces it and keeps that one.
  const CalibrationState::Versioned now = state.versioned();
  EXPECT_TRUE(state.replace_unchanged_since(now.version, with_ratio(2.5), file, kept, plant));
  EXPECT_DOUBLE_EQ(state.get().first.servo_deg_per_beam_deg, 2.5);
  EXPECT_TRUE(state.get().second);
  EXPECT_DOUBLE_EQ(saved_ratio(file), 2.5);
  EXPECT_DOUBLE_EQ(saved_ratio(kept), 3.0);
  EXPECT_DOUBLE_EQ(plant.handed.servo_deg_per_beam_deg, 2.5);
  EXPECT_EQ(plant.calls, 2);
  // Its own version is spent: the same correction a second time is refused.
  EXPECT_FALSE(state.replace_unchanged_since(now.version, with_ratio(2.0), file, kept, plant));
  EXPECT_DOUBLE_EQ(saved_ratio(file), 2.5);
}

}  // namespace
}  // namespace qbeam::daemon
