// Mode agent (docs/AGENTS.md) on the in-process simulated plant: the loop stepped by the test on
// the real clock, and on its own thread in lock-step, with the test writing the agent's side of
// the channel as the agent server does.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "loop/control_loop.hpp"
#include "qbeam/core/experiment.hpp"
#include "qbeam/core/random.hpp"
#include "qbeam/core/simulated_rig.hpp"
#include "support/test_loop.hpp"

namespace qbeam::daemon {
namespace {

using test::TestLoop;

ExperimentConfig paper() {
  ExperimentConfig config;
  EXPECT_FALSE(apply_preset(config, "paper"));
  return config;
}

/// The agent's side: actions and resets with increasing sequences.
class Agent {
 public:
  explicit Agent(TestLoop& loop) : channel_(loop->agent()) {}
  void act(std::uint64_t period, double angle_rad) {
    AgentAction a;
    a.sequence = ++sequence_;
    a.period = period;
    a.angle_rad = angle_rad;
    channel_.action.write(a);
    channel_.action_ready.signal();
  }
  void reset(std::uint64_t seed, double start_m) {
    AgentAction a;
    a.sequence = ++sequence_;
    a.reset = true;
    a.reset_seed = seed;
    a.reset_start_m = start_m;
    channel_.action.write(a);
    channel_.action_ready.signal();
  }
  [[nodiscard]] AgentObservation observation() const { return channel_.observation.read(); }
  [[nodiscard]] std::uint64_t sequence() const { return sequence_; }

 private:
  AgentChannel& channel_;
  std::uint64_t sequence_ = 0;
};

void start(TestLoop& loop, AgentClock clock, int deadline_misses = 5) {
  ASSERT_NE(loop->post(cmd::StartAgent{clock, true, true, 0, deadline_misses, Mode::kLqr}), 0U);
}

// On the real clock the newest action answering the previous period's observation is written in
// this period and held; a period without one is a miss; an action that comes late is used once;
// agent.deadline_misses misses in a row hand the ball to the fallback, which the agent and the
// status are told.
TEST(AgentMode, OnTheRealClockMissesAreCountedAndTheFallbackTakesTheBall) {
  TestLoop loop(paper());
  Agent agent(loop);
  start(loop, AgentClock::kRealTime, 3);
  loop.step();
  ASSERT_EQ(loop->status().mode, Mode::kAgent);
  agent.reset(7, 0.1);
  loop.step();  // the reset's period: placed after this reading
  EXPECT_TRUE(agent.observation().placing);
  loop.step();  // the episode's first reading
  AgentObservation obs = agent.observation();
  EXPECT_EQ(obs.iteration, 0);
  EXPECT_FALSE(obs.placing);
  EXPECT_NEAR(obs.position_m, 0.1, 0.01);
  EXPECT_DOUBLE_EQ(obs.angle_rad, 0.0);

  // On time: written the next period.
  agent.act(obs.period, 0.05);
  loop.step();
  obs = agent.observation();
  EXPECT_EQ(obs.iteration, 1);
  EXPECT_TRUE(obs.fresh);
  EXPECT_DOUBLE_EQ(obs.angle_rad, 0.05);
  EXPECT_EQ(obs.late, 0U);
  // None: held, a miss.
  loop.step();
  obs = agent.observation();
  EXPECT_FALSE(obs.fresh);
  EXPECT_DOUBLE_EQ(obs.angle_rad, 0.05);
  EXPECT_EQ(obs.misses, 1U);
  EXPECT_EQ(obs.misses_in_row, 1);
  // Late: it answers the observation of two periods ago, and is used once.
  agent.act(obs.period - 1, -0.05);
  loop.step();
  obs = agent.observation();
  EXPECT_TRUE(obs.fresh);
  EXPECT_DOUBLE_EQ(obs.angle_rad, -0.05);
  EXPECT_EQ(obs.late, 1U);
  EXPECT_EQ(obs.misses_in_row, 0);
  loop.step();
  EXPECT_FALSE(agent.observation().fresh);
  // Beyond the deadline: three misses in a row, and the LQR has the ball.
  loop.step();
  loop.step();
  obs = agent.observation();
  EXPECT_EQ(obs.end, AgentEnd::kFallback);
  EXPECT_EQ(obs.mode, Mode::kLqr);
  const LoopStatus st = loop->status();
  EXPECT_EQ(st.mode, Mode::kLqr);
  EXPECT_EQ(st.agent_end, AgentEnd::kFallback);
  EXPECT_EQ(st.agent_fallbacks, 1U);
  EXPECT_EQ(st.agent_deadline_misses, 4U);
  EXPECT_EQ(st.agent_late_actions, 1U);
  EXPECT_EQ(st.agent_actions, 2U);
  // Actions after that change nothing: the agent must connect again.
  agent.act(obs.period, 0.3);
  loop.step();
  EXPECT_EQ(loop->status().mode, Mode::kLqr);
  EXPECT_EQ(agent.observation().actions, 2U);
}

// Lock-step: each action is written, the simulated plant advances one period with it, and the
// reading that comes back is that period's: the same as the simulated rig run by hand from the
// reset's seed and start. Between actions nothing advances, and a mode posted meanwhile still
// applies at once.
TEST(AgentMode, InLockStepEachActionAdvancesThePlantOnePeriodWithIt) {
  const ExperimentConfig config = paper();
  TestLoop loop(config);
  std::thread rt([&loop] { loop.run(0.002); });
  Agent agent(loop);
  start(loop, AgentClock::kLockStep);
  ASSERT_TRUE(loop->wait_for([](const LoopStatus& st) { return st.mode == Mode::kAgent; }));
  const auto answer = [&agent](bool reset) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    for (;;) {
      const AgentObservation obs = agent.observation();
      if (obs.action_sequence >= agent.sequence() && !(reset && obs.placing)) {
        return obs;
      }
      if (std::chrono::steady_clock::now() > until) {
        ADD_FAILURE() << "no answer";
        return obs;
      }
      std::this_thread::yield();
    }
  };
  agent.reset(11, 0.12);
  const AgentObservation first = answer(true);
  const std::uint64_t periods = loop->status().periods;
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(loop->status().periods, periods);  // the agent is the clock
  agent.act(first.period, 0.1);
  const AgentObservation second = answer(false);
  agent.act(second.period, -0.2);
  const AgentObservation third = answer(false);

  SimulatedRig rig(config.plant, config.sensor, 1);
  rig.reseed(derive_seed(11, 3));
  rig.place_ball(0.12);
  rig.advance(config.learn.period_s, 0.0);
  EXPECT_DOUBLE_EQ(first.position_m, rig.measure().position_m);
  rig.advance(config.learn.period_s, 0.1);
  EXPECT_DOUBLE_EQ(second.position_m, rig.measure().position_m);
  rig.advance(config.learn.period_s, -0.2);
  EXPECT_DOUBLE_EQ(third.position_m, rig.measure().position_m);
  EXPECT_EQ(first.iteration, 0);
  EXPECT_EQ(second.iteration, 1);
  EXPECT_EQ(third.iteration, 2);
  EXPECT_DOUBLE_EQ(third.angle_rad, -0.2);
  EXPECT_EQ(third.period, first.period + 2);

  // A mode while the agent thinks: applied within the lock-step's wait, and the agent is told.
  const std::uint64_t ticket = loop->post(cmd::SetMode{Mode::kIdle});
  ASSERT_TRUE(loop->wait_applied(ticket, std::chrono::seconds(2)));
  EXPECT_EQ(loop->status().mode, Mode::kIdle);
  EXPECT_EQ(agent.observation().end, AgentEnd::kLeft);
  loop->request_stop();
  rt.join();
}

// An episode ends at an end stop (terminated) and at its length (truncated); between episodes
// the LQR holds the ball and actions change nothing.
TEST(AgentMode, EpisodesEndAtAnEndStopAndAtTheirLength) {
  TestLoop loop(paper());
  Agent agent(loop);
  ASSERT_NE(loop->post(cmd::StartAgent{AgentClock::kRealTime, true, true, 4, 1000, Mode::kLqr}),
            0U);
  loop.step();
  agent.reset(3, 0.2);
  loop.step();
  loop.step();
  for (int i = 0; i < 6; ++i) {
    agent.act(agent.observation().period, 0.0);
    loop.step();
  }
  EXPECT_EQ(agent.observation().end, AgentEnd::kMaxIterations);
  EXPECT_EQ(agent.observation().iteration, 4);
  EXPECT_EQ(loop->status().mode, Mode::kAgent);  // still the agent's, between episodes

  agent.reset(3, 0.05);
  loop.step();
  for (int i = 0; i < 400 && agent.observation().end == AgentEnd::kRunning; ++i) {
    agent.act(agent.observation().period, -0.3);  // tilted hard towards 0
    loop.step();
  }
  EXPECT_EQ(agent.observation().end, AgentEnd::kEndStop);
  EXPECT_EQ(agent.observation().episode, 2U);
}

// PUT /mode cannot enter it, and the loop refuses a lock-step agent on a plant that is not the
// simulation, or while learning.
TEST(AgentMode, OnlyAnAgentsConnectionEntersIt) {
  TestLoop loop(paper());
  ASSERT_NE(loop->post(cmd::SetMode{Mode::kAgent}), 0U);
  loop.step();
  EXPECT_EQ(loop->status().mode, Mode::kIdle);
  ASSERT_NE(loop->post(cmd::StartLearning{1}), 0U);
  loop.step();
  ASSERT_EQ(loop->status().mode, Mode::kLearn);
  start(loop, AgentClock::kRealTime);
  loop.step();
  EXPECT_EQ(loop->status().mode, Mode::kLearn);
  EXPECT_GE(loop->status().rejected_commands, 2U);
}

}  // namespace
}  // namespace qbeam::daemon
