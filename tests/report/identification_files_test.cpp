// The profile an identification writes: the fitted keys, and for a rig's record its angle limit,
// so that an experiment on the profile learns the rig's action grid.
#include "report/identification_files.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

IdentificationResult fitted() {
  IdentificationResult result;
  IdentifiedParameter viscous;
  viscous.key = "plant.viscous_friction_per_s";
  viscous.unit = "1/s";
  viscous.value = 1.4;
  viscous.excited = true;
  IdentifiedParameter breakaway = viscous;
  breakaway.key = "plant.breakaway_friction_cm_s2";
  breakaway.excited = false;  // not excited: left out of the profile
  result.parameters = {viscous, breakaway};
  return result;
}

TEST(IdentificationFiles, ARigsProfileHoldsItsAngleLimitAndASimulationsDoesNot) {
  IdentRecord record;
  record.period_s = 0.02;
  const auto rig = identification_json(record, fitted(), std::nullopt, 0.0, 19.9 * kRadPerDeg);
  EXPECT_EQ(rig.at("profile"), (nlohmann::json{{"plant.viscous_friction_per_s", 1.4},
                                               {"plant.angle_limit_deg", 19.9}}));
  const auto simulated = identification_json(record, fitted(), std::nullopt, 0.0);
  EXPECT_EQ(simulated.at("profile"), (nlohmann::json{{"plant.viscous_friction_per_s", 1.4}}));
}

// The finding of a rig with no stiction: a breakaway friction the excitation did not excite was
// left out of the profile, and the simulator learned with its default 28 cm/s^2.
TEST(IdentificationFiles, AnUnexcitedBreakawayTakesTheRollingFrictionNotTheDefault) {
  IdentificationResult result = fitted();
  IdentifiedParameter rolling = result.parameters.front();
  rolling.key = "plant.coulomb_friction_cm_s2";
  rolling.unit = "cm/s^2";
  rolling.value = 3.25;
  result.parameters.push_back(rolling);
  IdentRecord record;
  record.period_s = 0.02;
  const auto doc = identification_json(record, result, std::nullopt, 0.0);
  EXPECT_EQ(doc.at("profile"), (nlohmann::json{{"plant.viscous_friction_per_s", 1.4},
                                               {"plant.coulomb_friction_cm_s2", 3.25},
                                               {"plant.breakaway_friction_cm_s2", 3.25}}));
  // Excited, it is the fit's.
  result.parameters[1].excited = true;
  EXPECT_EQ(identification_json(record, result, std::nullopt, 0.0)
                .at("profile")
                .at("plant.breakaway_friction_cm_s2"),
            1.4);
}

}  // namespace
}  // namespace qbeam::daemon
