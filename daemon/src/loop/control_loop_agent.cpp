// The external agent's side of the control loop (docs/AGENTS.md): mode agent, on the loop's own
// period or in lock-step with the agent. Every function here runs on the loop's thread and is
// real-time safe: seqlock reads and writes, one nonblocking eventfd write a period, and in
// lock-step a poll() on the agent's eventfd that is the lock-step clock itself.
#include <poll.h>

#include <algorithm>
#include <cmath>

#include "loop/control_loop.hpp"
#include "qbeam/core/random.hpp"

namespace qbeam::daemon {
namespace {

/// A reading this close to either end of the beam is the ball at an end stop: the episode ends.
constexpr double kEndStopMargin_m = 0.005;
/// An episode's start is at least this far from either end.
constexpr double kStartMargin_m = 0.01;
/// Lock-step: how long the loop waits for an action before it applies the commands posted
/// meanwhile (an e-stop, a mode) and waits again.
constexpr int kLockStepWait_ms = 10;

}  // namespace

void ControlLoop::start_agent(const cmd::StartAgent& c) {
  if (state_.mode == Mode::kSafe || state_.mode == Mode::kLearn || state_.mode == Mode::kIdentify ||
      state_.mode == Mode::kAgent || !plant_->ready() ||
      (c.clock == AgentClock::kLockStep && plant_->kind() != PlantKind::kSim) ||
      c.deadline_misses < 1 ||
      (c.fallback != Mode::kLqr && c.fallback != Mode::kPid && c.fallback != Mode::kIdle)) {
    ++state_.rejected_commands;
    return;
  }
  ExternalAgent& e = external_;
  e.clock = c.clock;
  e.settle_ends = c.settle_ends;
  e.end_stops_end = c.end_stops_end;
  e.max_iterations = c.max_iterations > 0 ? c.max_iterations : config_.learn.max_iterations;
  e.deadline_misses = c.deadline_misses;
  e.fallback = c.fallback;
  // Actions written before this connection (an earlier agent's) are not this one's.
  // (The agent server waits for this command meanwhile: no write is in progress.)
  if (const auto newest = agent_channel_.action.try_read(16)) {
    e.applied_sequence = newest->sequence;
  }
  e.in_episode = false;
  e.placing = false;
  e.skip_observation = false;
  e.misses_in_row = 0;
  e.angle_rad = 0.0;
  e.end = AgentEnd::kRunning;
  e.actions = 0;
  e.late = 0;
  e.misses = 0;
  state_.agent_clock = c.clock;
  state_.agent_end = AgentEnd::kRunning;
  state_.agent_deadline_periods = c.deadline_misses;
  pid_.reset();
  lqr_.reset();
  lqr_.set_setpoint(config_.learn.setpoint_m);
  state_.mode = Mode::kAgent;
  publish_agent(Observation{}, 0.0);  // the agent server sees the mode before any period
}

void ControlLoop::begin_agent_episode(const AgentAction& reset, bool before_read) {
  ExternalAgent& e = external_;
  if (reset.reset_seed != 0) {
    agent_starts_ = Rng(derive_seed(reset.reset_seed, 1));
    plant_->reseed(derive_seed(reset.reset_seed, 3));
  }
  // Where the end stops end an episode, never where it would end at once: a start is then at
  // least kStartMargin_m from an end.
  const double length = config_.plant.beam_length_m;
  double x0 = reset.reset_start_m >= 0.0
                  ? reset.reset_start_m
                  : agent_starts_.uniform(config_.learn.start_min_m, config_.learn.start_max_m);
  if (e.end_stops_end) {
    x0 = std::clamp(x0, kStartMargin_m, length - kStartMargin_m);
  }
  ++state_.agent_episodes;
  e.in_episode = true;
  e.iteration = -1;
  e.goal_run = 0;
  e.misses_in_row = 0;
  e.angle_rad = 0.0;
  e.end = AgentEnd::kRunning;
  state_.agent_end = AgentEnd::kRunning;
  lqr_.reset();
  estimator_.reset();
  if (plant_->place_ball(x0)) {
    e.placing = false;
    e.skip_observation = !before_read;  // this period's reading is from before the placement
  } else {
    // A rig: the LQR carries the ball there and lets it come to rest (learn.placement_*).
    placement_.begin(x0, config_.learn.placement == Placement::kManual, state_.periods);
    e.placing = true;
    e.skip_observation = false;
  }
}

void ControlLoop::take_agent_action(const AgentAction& action, bool before_read) {
  ExternalAgent& e = external_;
  e.applied_sequence = action.sequence;
  if (action.reset) {
    begin_agent_episode(action, before_read);
    return;
  }
  if (!e.in_episode || e.placing) {
    return;  // between episodes the loop holds the ball itself; the agent server refuses these
  }
  const double limit = config_.learn.action_limit_rad;
  e.angle_rad = std::isfinite(action.angle_rad) ? std::clamp(action.angle_rad, -limit, limit) : 0.0;
  e.fresh = true;
  ++e.actions;
  ++state_.agent_actions;
  // On time: it answers the previous period's observation. Older: late, used once now.
  if (!before_read && action.period + 1 < state_.periods) {
    ++e.late;
    ++state_.agent_late_actions;
  }
}

double ControlLoop::update_agent(const Observation& obs) {
  ExternalAgent& e = external_;
  if (e.clock == AgentClock::kRealTime) {
    e.fresh = false;
    if (const auto action = agent_channel_.action.try_read(4);
        action && action->sequence > e.applied_sequence) {
      take_agent_action(*action, false);
    }
  }
  double angle = 0.0;
  if (!e.in_episode) {
    angle = lqr_.update(obs, period_s_);  // before the first reset and between episodes
  } else if (e.placing) {
    const BallPlacement::Step step = placement_.update(obs, state_.periods);
    angle = step.angle_rad;
    if (step.placed) {
      placement_.end();
      e.placing = false;
      angle = 0.0;
      e.angle_rad = 0.0;
      e.iteration = -1;  // this reading, at rest at the start, is the episode's first
    }
  }
  if (e.in_episode && !e.placing && !e.skip_observation) {
    // The episode's bookkeeping on this reading: the outcome of the angle written last period.
    ++e.iteration;
    e.reward = space_.reward(obs, e.in_effect_rad, e.before_effect_rad);
    const double length = config_.plant.beam_length_m;
    e.goal_run = space_.in_goal(obs) ? e.goal_run + 1 : 0;
    if (e.end_stops_end &&
        (obs.position_m <= kEndStopMargin_m || obs.position_m >= length - kEndStopMargin_m)) {
      e.end = AgentEnd::kEndStop;
    } else if (e.settle_ends && e.goal_run > config_.learn.settle_iterations) {
      e.end = AgentEnd::kSettled;  // the paper's settle rule, as a trial's
    } else if (e.iteration >= e.max_iterations) {
      e.end = AgentEnd::kMaxIterations;
    }
    if (e.end != AgentEnd::kRunning) {
      e.in_episode = false;
      state_.agent_end = e.end;
      e.angle_rad = 0.0;
      angle = 0.0;
      lqr_.reset();
      lqr_.set_setpoint(config_.learn.setpoint_m);  // a rig's placement moved it
    } else if (e.iteration == 0) {
      angle = 0.0;  // the agent answers this first reading from the next period on
    } else {
      if (e.clock == AgentClock::kRealTime && !e.fresh) {
        ++e.misses;
        ++state_.agent_deadline_misses;
        if (++e.misses_in_row >= e.deadline_misses) {
          e.end = AgentEnd::kFallback;
          state_.agent_end = AgentEnd::kFallback;
          ++state_.agent_fallbacks;
          e.in_episode = false;
          set_mode(plant_->ready() ? e.fallback : Mode::kIdle);  // tells the agent (leave_agent)
          publish_status();  // readers see the hand-over in this period
          return state_.mode == Mode::kLqr   ? lqr_.update(obs, period_s_)
                 : state_.mode == Mode::kPid ? pid_.update(obs, period_s_)
                                             : 0.0;
        }
      } else {
        e.misses_in_row = 0;
      }
      angle = e.angle_rad;  // the newest action, held until the next
    }
  }
  e.skip_observation = false;
  if (e.clock == AgentClock::kRealTime) {
    e.before_effect_rad = e.in_effect_rad;
    e.in_effect_rad = angle;  // lock-step wrote it ahead of the read (lockstep_once)
  }
  publish_agent(obs, angle);
  return angle;
}

void ControlLoop::publish_agent(const Observation& obs, double angle_rad) {
  const ExternalAgent& e = external_;
  AgentObservation out;
  out.period = state_.periods;
  out.episode = state_.agent_episodes;
  out.action_sequence = e.applied_sequence;
  out.time_s = obs.time_s;
  out.position_m = obs.position_m;
  out.velocity_m_s = obs.velocity_m_s;
  out.angle_rad = angle_rad;
  out.reward = e.reward;
  out.iteration = e.iteration;
  out.misses_in_row = e.misses_in_row;
  out.actions = e.actions;
  out.late = e.late;
  out.misses = e.misses;
  out.end = e.end;
  out.mode = state_.mode;
  out.fresh = e.fresh;
  out.placing = e.placing || (e.in_episode && e.iteration < 0);
  agent_channel_.observation.write(out);
  agent_channel_.observation_ready.signal();
}

void ControlLoop::leave_agent(Mode next) {
  ExternalAgent& e = external_;
  if (e.end == AgentEnd::kRunning) {
    e.end = AgentEnd::kLeft;
    state_.agent_end = AgentEnd::kLeft;
  }
  e.in_episode = false;
  if (e.placing) {
    placement_.end();
    e.placing = false;
  }
  state_.mode = next;  // the observation says where the ball went; set_mode sets it again
  publish_agent(Observation{0.0, state_.position_m, 0.0}, state_.angle_rad);
}

void ControlLoop::lockstep_once() {
  pollfd wait{agent_channel_.action_ready.fd(), POLLIN, 0};
  (void)::poll(&wait, 1, kLockStepWait_ms);
  (void)agent_channel_.action_ready.drain();
  const auto action = agent_channel_.action.try_read(4);
  if (!action || action->sequence <= external_.applied_sequence) {
    // The agent is thinking: the commands posted meanwhile still apply at once.
    if (apply_commands()) {
      publish_status();
    }
    return;
  }
  external_.fresh = false;
  take_agent_action(*action, true);
  // Written ahead of the read, which advances the simulated plant one period with it.
  const double angle = external_.in_episode ? external_.angle_rad : 0.0;
  plant_->write(angle);
  external_.before_effect_rad = external_.in_effect_rad;
  external_.in_effect_rad = angle;
  step();
}

}  // namespace qbeam::daemon
