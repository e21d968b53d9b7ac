#include "qbeam/core/lqr_controller.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <string>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/units.hpp"
#include "support/robustness_grid.hpp"

namespace qbeam {
namespace {

TEST(Lqr, ScalarRiccatiHasTheGoldenRatioSolution) {
  // x' = x + u, q = r = 1: P = (1 + √5)/2 and K = P / (1 + P), on a decoupled first state.
  LinearModel m{Eigen::Matrix3d::Zero(), Eigen::Vector3d(1.0, 0.0, 0.0)};
  m.a(0, 0) = 1.0;
  Eigen::Matrix3d q = Eigen::Matrix3d::Zero();
  q(0, 0) = 1.0;
  const Eigen::RowVector3d k = solve_discrete_lqr(m, q, 1.0);
  const double p = (1.0 + std::sqrt(5.0)) / 2.0;
  EXPECT_NEAR(k(0), p / (1.0 + p), 1e-9);
}

TEST(Lqr, DiscretisationMatchesIntegratingTheLinearModel) {
  BallBeamParams plant;
  const double period = 0.1;
  const LinearModel m = discretise_ball_beam(plant, period);
  // Integrate ż = A z + B u with small Euler steps from z = 0 under u = 1.
  const double k = 5.0 / 7.0 * plant.gravity_m_s2;
  const double c = plant.viscous_friction_per_s;
  const double tau = plant.servo_time_constant_s;
  double x = 0.0;
  double v = 0.0;
  double alpha = 0.0;
  constexpr int kSteps = 100000;
  const double h = period / kSteps;
  for (int i = 0; i < kSteps; ++i) {
    const double dx = v;
    const double dv = -c * v + k * alpha;
    const double dalpha = (1.0 - alpha) / tau;
    x += h * dx;
    v += h * dv;
    alpha += h * dalpha;
  }
  EXPECT_NEAR(m.b(0), x, 1e-6);
  EXPECT_NEAR(m.b(1), v, 1e-5);
  EXPECT_NEAR(m.b(2), alpha, 1e-5);
  EXPECT_NEAR(m.a(0, 1), (1.0 - std::exp(-c * period)) / c, 1e-9);
}

TEST(Lqr, ClosedLoopIsStableAtThePapersAndAFastPeriod) {
  for (double period : {0.3192, 0.1, 0.01}) {
    const LqrController lqr(LqrParams{}, BallBeamParams{}, SensorParams{}, period, 0.2, 0.35);
    const LinearModel m = discretise_ball_beam(BallBeamParams{}, period);
    const Eigen::Matrix3d closed = m.a - m.b * lqr.gain();
    const auto eigenvalues = closed.eigenvalues();
    for (Eigen::Index i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs(eigenvalues(i)), 1.0) << "period " << period;
    }
    // The filter converges too: the error dynamics (I − K C) A are stable.
    Eigen::Matrix3d error = m.a - lqr.observer().gain() * m.a.row(0);
    const auto filter = error.eigenvalues();
    for (Eigen::Index i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs(filter(i)), 1.0) << "period " << period;
    }
  }
}

TEST(Lqr, BrysonsScalesSetTheStiffness) {
  // A smaller position scale is a stiffer controller (a larger position gain).
  const BallBeamParams plant;
  const Eigen::RowVector3d loose = design_lqr_gain(plant, 0.1, 0.05, 0.35);
  const Eigen::RowVector3d stiff = design_lqr_gain(plant, 0.1, 0.01, 0.35);
  EXPECT_GT(loose(0), 0.0);
  EXPECT_GT(stiff(0), loose(0));
}

TEST(Lqr, FrictionCompensationBreaksABallAwayOutsideTheBandOnly) {
  // A ball at rest 1.5 cm short of the setpoint: the compensation alone is the breakaway tilt,
  // asin(7/5 · μs / g); within the band, none; rolling away from the setpoint, none.
  BallBeamParams plant;
  plant.breakaway_friction_m_s2 = 0.4;
  plant.coulomb_friction_m_s2 = 0.25;
  const FrictionCompensation friction(plant, 0.007);
  EXPECT_NEAR(friction.angle_rad(0.015, 0.0), std::asin(1.4 * 0.4 / plant.gravity_m_s2), 1e-12);
  EXPECT_NEAR(friction.angle_rad(-0.015, 0.0), -std::asin(1.4 * 0.4 / plant.gravity_m_s2), 1e-12);
  EXPECT_NEAR(friction.angle_rad(0.015, 0.05), std::asin(1.4 * 0.25 / plant.gravity_m_s2), 1e-12);
  EXPECT_EQ(friction.angle_rad(0.015, -0.05), 0.0);
  EXPECT_EQ(friction.angle_rad(0.005, 0.0), 0.0);
}

TEST(Lqr, TheFilterFindsTheVelocityOfABallRollingAtConstantSpeed) {
  // Readings of a ball rolling at 5 cm/s on a level beam without drag: the estimate converges to
  // 5 cm/s.
  BallBeamParams plant;
  plant.viscous_friction_per_s = 0.0;
  BallObserver observer(plant, SensorParams{}, 0.02);
  double v = 0.0;
  for (int i = 0; i < 500; ++i) {
    v = observer.correct(0.05 + 0.05 * 0.02 * i)(1);
    observer.predict(0.0);
  }
  EXPECT_NEAR(v, 0.05, 0.002);
}

// Designed from each rig's model, the LQR brings the ball from 5 cm into ±1 cm of 20 cm and holds
// it, in under 8 s at the paper's period and under 3 s at 20 ms, on every point of the grid.
TEST(Lqr, SettlesOnEveryPointOfTheRobustnessGrid) {
  int points = 0;
  EXPECT_EQ(test::grid_failures(make_lqr, "lqr", points), "");
  EXPECT_EQ(points, 96);
}

// The design's viscous friction stands in for the plant's in the gain, the filter and the
// compensation alike; 0 leaves the plant's.
TEST(Lqr, TheDesignsViscousFrictionIsThePlantModelsWhenUnset) {
  BallBeamParams light;
  light.viscous_friction_per_s = 0.5;
  LqrParams params;
  const LqrController plain(params, BallBeamParams{}, SensorParams{}, 0.3192, 0.2, 0.35);
  const LqrController on_light(params, light, SensorParams{}, 0.3192, 0.2, 0.35);
  params.design_viscous_friction_per_s = 0.5;
  const LqrController designed_light(params, BallBeamParams{}, SensorParams{}, 0.3192, 0.2, 0.35);
  EXPECT_TRUE(designed_light.gain().isApprox(on_light.gain(), 1e-12));
  EXPECT_FALSE(designed_light.gain().isApprox(plain.gain(), 1e-3));
}

/// The ball from `start_cm` on a rig the LQR was not designed from, whose beam turns `linkage` ×
/// the command: held when it never reaches an end stop and is in the goal state (16-24 cm) for
/// the last 10 s of 38 s.
bool holds(const LqrParams& lqr_params, double start_cm, double viscous_per_s, double rolling_cm_s2,
           double breakaway_cm_s2, double lag_s, double linkage) {
  ExperimentConfig paper;
  apply_preset(paper, "paper");
  ExperimentConfig rig = paper;
  rig.plant.viscous_friction_per_s = viscous_per_s;
  rig.plant.coulomb_friction_m_s2 = rolling_cm_s2 * kMPerCm;
  rig.plant.breakaway_friction_m_s2 = breakaway_cm_s2 * kMPerCm;
  rig.plant.servo_time_constant_s = lag_s;
  rig.eval.iterations = static_cast<int>(std::ceil(38.0 / rig.learn.period_s));
  LqrController lqr(lqr_params, paper.plant, paper.sensor, rig.learn.period_s, rig.learn.setpoint_m,
                    rig.plant.angle_limit_rad);
  struct Linked final : Controller {
    Linked(Controller& wrapped, double by) : inner(wrapped), gain(by) {}
    double update(const Observation& o, double dt_s) override {
      return gain * inner.update(o, dt_s);
    }
    void reset() override { inner.reset(); }
    Controller& inner;
    double gain;
  } linked(lqr, linkage);
  const LearningSpace space(rig.learn, rig.plant.beam_length_m);
  const ControllerEvaluation e = evaluate_controller(rig, space, linked, "lqr", start_cm * kMPerCm);
  return !e.reached_end_stop && e.goal_band.settled && e.goal_band.settling_time_s <= 28.0;
}

// Before a rig is identified, placement and the fallback run the LQR of unidentified_rig_lqr()
// on the nominal model. At the paper's period the nominal design lets the ball swing on a light
// rig with no rolling friction (viscous 0.5 1/s); the unidentified rig's design holds it there
// and on every rig of a spread over friction, lag and a linkage off by 20-25 %, from near
// either end (tests/bench/unidentified_baselines runs the whole range).
TEST(Lqr, TheUnidentifiedRigsDesignHoldsRigsTheNominalOneLetsSwing) {
  ExperimentConfig nominal;
  apply_preset(nominal, "paper");
  ExperimentConfig unidentified = nominal;
  apply_unidentified_rig_lqr(unidentified);
  EXPECT_DOUBLE_EQ(unidentified.lqr.design_viscous_friction_per_s, 0.5);
  EXPECT_FALSE(holds(nominal.lqr, 37.4, 0.5, 0.0, 0.0, 0.05, 1.0));
  EXPECT_TRUE(holds(unidentified.lqr, 37.4, 0.5, 0.0, 0.0, 0.05, 1.0));
  std::string misses;
  for (const double c : {0.5, 2.0, 6.0}) {
    for (const double rolling : {0.0, 20.0}) {
      for (const double above : {0.0, 15.0}) {
        for (const double lag : {0.0, 0.08}) {
          for (const double linkage : {0.8, 1.25}) {
            for (const double start : {2.0, 38.0}) {
              if (!holds(unidentified.lqr, start, c, rolling, rolling + above, lag, linkage)) {
                misses += "c " + std::to_string(c) + ", rolling " + std::to_string(rolling) +
                          ", breakaway " + std::to_string(rolling + above) + ", lag " +
                          std::to_string(lag) + ", linkage " + std::to_string(linkage) + ", from " +
                          std::to_string(start) + "\n";
              }
            }
          }
        }
      }
    }
  }
  EXPECT_EQ(misses, "");
}

TEST(Lqr, PushesTheBallTowardsTheSetpoint) {
  LqrController lqr(LqrParams{}, BallBeamParams{}, SensorParams{}, 0.1, 0.2, 0.35);
  EXPECT_GT(lqr.update(Observation{0.0, 0.1, 0.0}, 0.1), 0.0);
  lqr.reset();
  EXPECT_LT(lqr.update(Observation{0.0, 0.3, 0.0}, 0.1), 0.0);
}

}  // namespace
}  // namespace qbeam
