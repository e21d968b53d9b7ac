// The real-time loop on the in-process simulated plant, stepped directly (deterministic) and on
// its own thread against hostile producers and consumers.
#include "loop/control_loop.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <optional>
#include <thread>
#include <variant>

#include "qbeam/core/experiment.hpp"
#include "qbeam/core/units.hpp"
#include "support/test_loop.hpp"

namespace qbeam::daemon {
namespace {

ExperimentConfig preset(const char* name) {
  ExperimentConfig config;
  EXPECT_FALSE(apply_preset(config, name));
  return config;
}

using test::TestLoop;

std::unique_ptr<TestLoop> make_loop(const ExperimentConfig& config) {
  return std::make_unique<TestLoop>(config);
}

cmd::SetMode mode(Mode m) { return cmd::SetMode{m}; }

/// Steps until the learning session ends (or a bound), draining the rings as housekeeping does.
void learn(TestLoop& loop, int trials) {
  ASSERT_NE(loop->post(cmd::StartLearning{trials}), 0U);
  for (int i = 0; i < 2'000'000; ++i) {
    loop.step();
    while (loop->pop_telemetry()) {
    }
    if (loop->status().sessions_completed > 0 && loop->status().mode == Mode::kIdle) {
      return;
    }
  }
  FAIL() << "learning session did not end";
}

/// Off the loop: extract the policy, fit the network, hand both in by pointer.
void install_controllers(TestLoop& loop) {
  install_learned(loop.handle());
  loop.step();
}

/// Runs `periods` periods in a mode; returns the positions seen.
std::vector<double> run_mode(TestLoop& loop, Mode m, int periods) {
  EXPECT_NE(loop->post(mode(m)), 0U);
  std::vector<double> x;
  for (int i = 0; i < periods; ++i) {
    loop.step();
    while (auto s = loop->pop_telemetry()) {
      x.push_back(s->position_m);
    }
  }
  EXPECT_EQ(loop->status().mode, m);
  return x;
}

TEST(ControlLoop, LearnsThePaperProtocolThenTheNetworkHoldsTheBallInTheGoalState) {
  const ExperimentConfig config = preset("paper");
  auto loop = make_loop(config);
  learn(*loop, config.learn.trials);
  const LoopStatus after = (*loop)->status();
  EXPECT_EQ(after.trials, 20);
  EXPECT_GT(after.q_updates, 200U);
  int summaries = 0;
  int settled = 0;
  while (auto t = (*loop)->pop_trial()) {
    EXPECT_EQ(t->trial, summaries);
    settled += t->ended == TrialEnd::kSettled ? 1 : 0;
    ++summaries;
  }
  EXPECT_EQ(summaries, 20);
  EXPECT_EQ(settled, after.settled_trials);
  install_controllers(*loop);
  // From wherever learning left the ball: after 60 s the network holds it in [16, 24] cm.
  const auto x = run_mode(*loop, Mode::kNetwork, 200);
  for (std::size_t i = x.size() - 20; i < x.size(); ++i) {
    EXPECT_GE(x[i], 0.16 - 0.02) << i;
    EXPECT_LE(x[i], 0.24 + 0.02) << i;
  }
}

TEST(ControlLoop, FinePresetLearnedOnlineSettlesTheBallWithTabularAndNetwork) {
  // Over seeds 1-5: the worst error of the last 30 periods (4.5 s) within 3 cm. Measured: the
  // network on 5 of 5 (0.3-2.8 cm), the tabular controller on 2 of 5 (0.4 and 2.0 cm; the
  // others 3.9-9.2 cm).
  int network_held = 0;
  int tabular_held = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    ExperimentConfig config = preset("fine");
    config.run.seed = static_cast<int>(seed);
    config.learn.model = ModelUse::kOff;  // the loop learns model-free (value iteration: offline)
    config.net.refine_generations = 0;    // the network as fitted to what the loop learned
    auto loop = std::make_unique<TestLoop>(config, derive_seed(seed, 3));
    learn(*loop, 300);
    install_controllers(*loop);
    for (const Mode m : {Mode::kTabular, Mode::kNetwork}) {
      const auto x = run_mode(*loop, m, 150);
      double worst = 0.0;
      for (std::size_t i = x.size() - 30; i < x.size(); ++i) {
        worst = std::max(worst, std::abs(x[i] - 0.20));
      }
      (m == Mode::kTabular ? tabular_held : network_held) += worst < 0.03 ? 1 : 0;
      std::printf("seed %llu %s: worst %.2f cm\n", static_cast<unsigned long long>(seed),
                  kModeNames[static_cast<std::size_t>(m)].data(), worst * 100);
    }
  }
  EXPECT_GE(network_held, 4);
  EXPECT_GE(tabular_held, 2);
}

TEST(ControlLoop, BaselinePlacementCarriesTheBallToEachStartAndOnlyTrialsLearn) {
  // learn.placement baseline on the simulation, as on a rig that cannot teleport the ball: before
  // each trial the LQR carries the ball to the random start and waits until it rests there.
  ExperimentConfig config = preset("paper");
  config.learn.placement = Placement::kBaseline;
  config.learn.trials = 5;
  auto loop = make_loop(config);
  ASSERT_NE((*loop)->post(cmd::StartLearning{config.learn.trials, 7}), 0U);
  std::vector<double> targets;
  std::vector<int> placing_periods(5, 0);
  std::uint64_t q_updates_while_placing = 0;
  std::uint64_t q_at_placement = 0;  // published as each placement begins and ends
  for (int i = 0; i < 200'000; ++i) {
    const LoopStatus before = (*loop)->status();
    loop->step();
    while ((*loop)->pop_telemetry()) {
    }
    const LoopStatus st = (*loop)->status();
    if (st.placement == PlacementState::kPlacing) {
      if (before.placement != PlacementState::kPlacing) {
        targets.push_back(st.placement_target_m);
        q_at_placement = st.q_updates;
        EXPECT_EQ(st.placement_attempt, 1);  // the simulated ball always gets there first time
      }
      ++placing_periods[std::min<std::size_t>(targets.size() - 1, 4)];
    } else if (before.placement == PlacementState::kPlacing) {
      q_updates_while_placing += st.q_updates - q_at_placement;
    }
    if (st.sessions_completed > 0 && st.mode == Mode::kIdle) {
      break;
    }
  }
  ASSERT_EQ(targets.size(), 5U);
  EXPECT_EQ(q_updates_while_placing, 0U);  // placement periods are not learning periods
  std::uint64_t iterations = 0;
  int n = 0;
  while (auto t = (*loop)->pop_trial()) {
    ASSERT_LT(n, 5);
    // Each trial starts where its placement left the ball: at the start, within the tolerance.
    EXPECT_NEAR(t->start_m, targets[static_cast<std::size_t>(n)],
                config.learn.placement_tolerance_m)
        << "trial " << n;
    iterations += static_cast<std::uint64_t>(t->iterations);
    ++n;
  }
  EXPECT_EQ(n, 5);
  EXPECT_EQ((*loop)->status().q_updates, iterations);
  // Resting takes learn.placement_rest_s (1 s: 4 periods of 0.3192 s) at least.
  for (const int periods : placing_periods) {
    EXPECT_GE(periods, 4);
  }
}

TEST(ControlLoop, ManualPlacementWaitsForThePersonAndAPausedPlacementResumes) {
  ExperimentConfig config = preset("paper");
  config.learn.placement = Placement::kManual;
  auto loop = make_loop(config);
  ASSERT_NE((*loop)->post(cmd::StartLearning{2}), 0U);
  for (int i = 0; i < 50; ++i) {
    loop->step();
  }
  LoopStatus st = (*loop)->status();
  EXPECT_EQ(st.mode, Mode::kLearn);
  EXPECT_EQ(st.placement, PlacementState::kWaiting);
  EXPECT_EQ(st.iteration, 0);
  EXPECT_EQ(st.q_updates, 0U);
  EXPECT_EQ(st.angle_rad, 0.0);  // level for the person's hand
  EXPECT_GT(st.placement_elapsed_s, 10.0);
  ASSERT_NE((*loop)->post(cmd::ContinueTrial{}), 0U);
  for (int i = 0; i < 40; ++i) {
    loop->step();
  }
  st = (*loop)->status();
  EXPECT_NE(st.placement, PlacementState::kPlacing);  // manual: never the baseline
  EXPECT_GT(st.q_updates, 0U);                        // trial 1 ran and learned
  // Continue when nothing waits is refused.
  const auto rejected = st.rejected_commands;
  ASSERT_NE((*loop)->post(cmd::ContinueTrial{}), 0U);
  loop->step();
  EXPECT_EQ((*loop)->status().rejected_commands, rejected + 1);

  // A baseline placement that never gets the ball to rest (a 0.1 mm tolerance) pauses the
  // session after its attempts, the baseline holding the ball; continue tries again.
  ExperimentConfig strict = preset("paper");
  strict.learn.placement = Placement::kBaseline;
  strict.learn.placement_tolerance_m = 1e-4;
  strict.learn.placement_rest_speed_m_s = 1e-4;
  strict.learn.placement_timeout_s = 3.0;
  strict.learn.placement_attempts = 2;
  auto paused = make_loop(strict);
  ASSERT_NE((*paused)->post(cmd::StartLearning{1}), 0U);
  for (int i = 0; i < 40; ++i) {  // 12.8 s: two attempts of 3 s, then paused
    paused->step();
  }
  st = (*paused)->status();
  EXPECT_EQ(st.placement, PlacementState::kPaused);
  EXPECT_EQ(st.placement_attempt, 2);
  EXPECT_EQ(st.q_updates, 0U);
  EXPECT_NEAR(st.position_m, st.placement_target_m, 0.03);  // held near the start
  ASSERT_NE((*paused)->post(cmd::ContinueTrial{}), 0U);
  paused->step();
  st = (*paused)->status();
  EXPECT_EQ(st.placement, PlacementState::kPlacing);
  EXPECT_EQ(st.placement_attempt, 1);
}

TEST(ControlLoop, ModesNeedWhatTheyRunAndSafeIsLatched) {
  auto loop = make_loop(preset("paper"));
  TestLoop& l = *loop;
  ASSERT_NE(l->post(mode(Mode::kNetwork)), 0U);  // nothing installed yet
  l.step();
  EXPECT_EQ(l->status().mode, Mode::kIdle);
  ASSERT_NE(l->post(cmd::Estop{}), 0U);
  ASSERT_NE(l->post(mode(Mode::kPid)), 0U);
  l.step();
  for (int i = 0; i < 20; ++i) {
    l.step();
  }
  EXPECT_EQ(l->status().mode, Mode::kSafe);
  EXPECT_EQ(l->status().rejected_commands, 2U);
  while (auto s = l->pop_telemetry()) {
    if (s->mode == Mode::kSafe) {
      EXPECT_EQ(s->angle_rad, 0.0);  // beam level
    }
  }
  ASSERT_NE(l->post(cmd::ResetFault{}), 0U);
  ASSERT_NE(l->post(mode(Mode::kManual)), 0U);
  for (int i = 0; i < 17; ++i) {
    l.step();
  }
  EXPECT_EQ(l->status().mode, Mode::kManual);
}

/// An identification's run as Identifications builds one.
IdentificationRun* identification_run(const ExperimentConfig& config, double duration_s) {
  ExcitationParams params;
  params.duration_s = duration_s;
  params.period_s = 0.02;
  return new IdentificationRun(params, config.plant, config.sensor);  // NOLINT: the loop owns it
}

/// Steps until the loop hands a run back (or a bound); the run, with the telemetry seen.
std::unique_ptr<IdentificationRun> step_until_handed_back(TestLoop& loop,
                                                          std::vector<TelemetrySample>& samples,
                                                          int bound) {
  std::unique_ptr<IdentificationRun> back;
  for (int i = 0; i < bound && !back; ++i) {
    loop.step();
    while (auto s = loop->pop_telemetry()) {
      samples.push_back(*s);
    }
    loop->free_retired([&](std::unique_ptr<IdentificationRun> run) { back = std::move(run); });
  }
  return back;
}

TEST(ControlLoop, AnIdentificationRecordsEveryPeriodAtItsOwnPeriodThenGoesBackToItsMode) {
  const ExperimentConfig config = preset("paper");  // a period of 0.3192 s
  auto loop = make_loop(config);
  TestLoop& l = *loop;
  ASSERT_NE(l->post(mode(Mode::kLqr)), 0U);
  l.step();
  ASSERT_NE(l->post(cmd::StartIdentification{identification_run(config, 10.0)}), 0U);
  std::vector<TelemetrySample> samples;
  const auto run = step_until_handed_back(l, samples, 2000);
  ASSERT_TRUE(run);
  EXPECT_EQ(run->how_ended(), IdentificationEnd::kCompleted);
  ASSERT_EQ(run->periods(), 500);
  EXPECT_EQ(run->rows(), 500U);
  // The LQR that held the ball before holds it again.
  EXPECT_EQ(run->resumed(), std::optional<Mode>(Mode::kLqr));
  EXPECT_EQ(l->status().mode, Mode::kLqr);
  EXPECT_EQ(l->status().identification_rows, 500);
  // The plant advanced 0.02 s a period while the record ran; the period after its last row
  // levels the beam and is the last at 0.02 s.
  std::vector<double> identify_times;
  for (const auto& s : samples) {
    if (s.mode == Mode::kIdentify) {
      identify_times.push_back(s.time_s);
    }
  }
  ASSERT_EQ(identify_times.size(), 500U);
  for (std::size_t k = 1; k < identify_times.size(); ++k) {
    ASSERT_NEAR(identify_times[k] - identify_times[k - 1], 0.02, 1e-9) << k;
  }
  const IdentRecord record = run->record();
  EXPECT_EQ(record.position_m.size(), 500U);
  double largest_rad = 0.0;
  for (const double u : record.command_rad) {
    largest_rad = std::max(largest_rad, std::abs(u));
  }
  EXPECT_GT(largest_rad, 5.0 * kRadPerDeg);  // the steps are there
  const auto after = std::find_if(samples.begin(), samples.end(),
                                  [&](const auto& s) { return s.time_s > identify_times.back(); });
  ASSERT_NE(after, samples.end());
  EXPECT_EQ(after->mode, Mode::kLqr);
  EXPECT_EQ(after->angle_rad, 0.0);  // the period that ends the record levels the beam
  EXPECT_NEAR(after->time_s - identify_times.back(), 0.02, 1e-9);
  l.step();
  while (auto s = l->pop_telemetry()) {
    EXPECT_EQ(s->mode, Mode::kLqr);
    EXPECT_NEAR(s->time_s - after->time_s, config.learn.period_s, 1e-9);  // back to its own
  }
}

TEST(ControlLoop, AStoppedIdentificationGoesBackToItsModeOrToLqrWhenThatControllerIsGone) {
  const ExperimentConfig config = preset("paper");
  auto loop = make_loop(config);
  TestLoop& l = *loop;
  install_controllers(l);
  std::vector<TelemetrySample> samples;
  for (const Mode before : {Mode::kPid, Mode::kNetwork, Mode::kManual, Mode::kIdle}) {
    ASSERT_NE(l->post(mode(before)), 0U);
    l.step();
    ASSERT_EQ(l->status().mode, before);
    ASSERT_NE(l->post(cmd::StartIdentification{identification_run(config, 10.0)}), 0U);
    for (int i = 0; i < 20; ++i) {
      l.step();
    }
    ASSERT_NE(l->post(cmd::StopIdentification{}), 0U);
    auto run = step_until_handed_back(l, samples, 5);
    ASSERT_TRUE(run);
    EXPECT_EQ(run->how_ended(), IdentificationEnd::kStopped);
    EXPECT_EQ(run->resumed(), std::optional<Mode>(before)) << mode_name(before);
    EXPECT_EQ(l->status().mode, before) << mode_name(before);
  }
  // Tabular, whose policy goes with Q while the record runs: the LQR takes the ball instead.
  ASSERT_NE(l->post(mode(Mode::kTabular)), 0U);
  l.step();
  ASSERT_EQ(l->status().mode, Mode::kTabular);
  ASSERT_NE(l->post(cmd::StartIdentification{identification_run(config, 10.0)}), 0U);
  l.step();
  ASSERT_NE(l->post(cmd::ResetQ{}), 0U);
  l.step();
  ASSERT_NE(l->post(cmd::StopIdentification{}), 0U);
  auto run = step_until_handed_back(l, samples, 5);
  ASSERT_TRUE(run);
  EXPECT_EQ(run->resumed(), std::optional<Mode>(Mode::kLqr));
  EXPECT_EQ(l->status().mode, Mode::kLqr);
}

TEST(ControlLoop, AnIdentificationEndsStoppedOnAStopAModeOrAnEstopAndIsRefusedWhileLearning) {
  const ExperimentConfig config = preset("paper");
  auto loop = make_loop(config);
  TestLoop& l = *loop;
  std::vector<TelemetrySample> samples;
  ASSERT_NE(l->post(cmd::StartLearning{1}), 0U);
  ASSERT_NE(l->post(cmd::StartIdentification{identification_run(config, 10.0)}), 0U);
  auto refused = step_until_handed_back(l, samples, 5);
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->how_ended(), IdentificationEnd::kRefused);
  EXPECT_EQ(l->status().mode, Mode::kLearn);
  ASSERT_NE(l->post(cmd::StopLearning{}), 0U);
  l.step();

  const std::array<std::pair<CommandBody, Fault>, 3> endings{
      {{cmd::StopIdentification{}, Fault::kNone},
       {mode(Mode::kPid), Fault::kNone},
       {cmd::Estop{}, Fault::kEstop}}};
  for (const auto& [ending, fault] : endings) {
    ASSERT_NE(l->post(cmd::StartIdentification{identification_run(config, 10.0)}), 0U);
    for (int i = 0; i < 50; ++i) {
      l.step();
    }
    ASSERT_EQ(l->status().mode, Mode::kIdentify);
    ASSERT_NE(l->post(cmd::StartLearning{1}), 0U);  // refused while it records
    ASSERT_NE(l->post(OwnedCommand(Command{ending, 0})), 0U);
    auto run = step_until_handed_back(l, samples, 5);
    ASSERT_TRUE(run);
    EXPECT_EQ(run->how_ended(), IdentificationEnd::kStopped);
    EXPECT_EQ(run->fault(), fault);
    EXPECT_EQ(run->rows(), 50U);
    // Only a stop gives the ball back; a mode or an e-stop chose what follows.
    EXPECT_EQ(run->resumed().has_value(), std::holds_alternative<cmd::StopIdentification>(ending));
    EXPECT_NE(l->status().mode, Mode::kLearn);
    if (fault == Fault::kEstop) {
      EXPECT_EQ(l->status().mode, Mode::kSafe);
    }
  }
}

TEST(ControlLoop, PidAndLqrBalanceTheBallThroughTheLoop) {
  for (const Mode m : {Mode::kPid, Mode::kLqr}) {
    auto loop = make_loop(preset("paper"));
    const auto x = run_mode(*loop, m, 100);
    EXPECT_NEAR(x.back(), 0.20, 0.01) << kModeNames[static_cast<std::size_t>(m)];
  }
}

TEST(ControlLoop, RunsOnItsThreadWhileOthersPostReadAndStarveIt) {
  // The loop at 1 kHz wall time; one thread floods commands, one reads status, and nobody
  // drains telemetry for a while, so its ring overflows (counted) without blocking the loop.
  const ExperimentConfig config = preset("paper");
  auto loop = make_loop(config);
  TestLoop& l = *loop;
  std::thread rt([&] { l.run(0.001); });
  std::atomic<bool> stop{false};
  std::thread producer([&] {
    for (int i = 0; !stop.load(); ++i) {
      (void)l->post(cmd::SetManualAngle{i % 2 == 0 ? 0.01 : -0.01});
      if (i % 50 == 0) {
        (void)l->post(mode(i % 100 == 0 ? Mode::kPid : Mode::kManual));
      }
    }
  });
  std::thread reader([&] {
    while (!stop.load()) {
      const LoopStatus s = l->status();
      EXPECT_LE(s.overruns, s.periods + 1);
      Eigen::MatrixXd q;
      Eigen::MatrixXi visits;
      l->read_q(q, visits);
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  stop = true;
  producer.join();
  reader.join();
  l->request_stop();
  rt.join();
  std::uint64_t received = 0;
  std::uint64_t last = 0;
  while (auto s = l->pop_telemetry()) {
    EXPECT_TRUE(received == 0 || s->sequence > last);
    last = s->sequence;
    ++received;
  }
  const LoopStatus s = l->status();
  EXPECT_GT(s.periods, 100U);  // 1500 at best; a loaded machine skips periods, counted
  EXPECT_EQ(received + s.telemetry_drops, s.periods);
  EXPECT_EQ(l->latency().wakeup.samples, s.periods);  // published once more as run() ends
}

}  // namespace
}  // namespace qbeam::daemon
