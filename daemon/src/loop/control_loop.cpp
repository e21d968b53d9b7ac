#include "loop/control_loop.hpp"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <ctime>

#include "common/clock.hpp"
#include "qbeam/core/experiment.hpp"
#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/random.hpp"

namespace qbeam::daemon {
namespace {

constexpr double kStatusInterval_s = 0.016;  ///< between status snapshots while nothing changes
constexpr double kLatencyInterval_s = 1.0;   ///< between latency snapshots

/// The loop learns model-free (value iteration does not fit in a period), so its agent keeps no
/// transition counts: for the fine preset that is 20 MB less locked memory.
LearningParams model_free(LearningParams params) {
  params.model = ModelUse::kOff;
  return params;
}

/// Overloaded lambdas for std::visit.
template <class... F>
struct Overloaded : F... {
  using F::operator()...;
};
template <class... F>
Overloaded(F...) -> Overloaded<F...>;  // clang 14 does not deduce aggregates' arguments yet

}  // namespace

ControlLoop::ControlLoop(const ExperimentConfig& config, std::unique_ptr<Plant> plant)
    : config_(config),
      plant_(std::move(plant)),
      space_(config.learn, config.plant.beam_length_m),
      agent_(space_.states(), space_.actions(), model_free(config.learn),
             derive_seed(static_cast<std::uint64_t>(config.run.seed), 2)),
      learner_(space_, agent_, config.learn),
      estimator_(config.estimator),
      starts_(derive_seed(static_cast<std::uint64_t>(config.run.seed), 1)),
      pid_(make_pid(config)),
      lqr_(make_lqr(config)),
      placement_(config_.learn, config_.sensor.noise_m, config_.learn.period_s, lqr_,
                 config_.plant.beam_length_m),
      agent_starts_(derive_seed(static_cast<std::uint64_t>(config.run.seed), 4)),
      period_s_(config.learn.period_s),
      q_out_(2 * static_cast<std::size_t>(space_.states() * space_.actions())) {
  state_.setpoint_m = config.learn.setpoint_m;
  state_.max_iterations = config.learn.max_iterations;
  state_.settle_iterations = config.learn.settle_iterations;
  publish_q();
  publish_status();
}

ControlLoop::~ControlLoop() {
  // The loop's thread has ended: what it holds, what it retired and what is still queued is freed
  // here, each by the one type that owns such objects.
  const OwnedCommand tabular(cmd::InstallTabular{tabular_});
  const OwnedCommand network(cmd::InstallNetwork{network_});
  const OwnedCommand identification(cmd::StartIdentification{identification_});
  while (auto r = retired_.consumer().try_pop()) {
    const OwnedCommand retired(*r);
  }
  while (auto c = commands_in_.try_pop()) {
    const OwnedCommand queued(*c);
  }
}

void ControlLoop::load_state(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
  // Before the loop's thread starts, the thread that loads its state is the only one with it.
  const OnThread before_start(rt::loop_thread);
  agent_.load(q, visits);
  publish_q();
}

void ControlLoop::publish_q() {
  const auto& q = agent_.q();
  const auto& visits = agent_.visits();
  const auto cells = static_cast<std::size_t>(q.size());
  const auto cols = static_cast<std::size_t>(q.cols());
  q_out_.write([&](std::size_t i) -> std::uint64_t {
    const std::size_t cell = i % cells;
    const auto s = static_cast<Eigen::Index>(cell / cols);
    const auto a = static_cast<Eigen::Index>(cell % cols);
    if (i < cells) {
      return std::bit_cast<std::uint64_t>(q(s, a));
    }
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(visits(s, a)));
  });
}

void ControlLoop::publish_status() {
  state_.q_updates = static_cast<std::uint64_t>(agent_.updates());
  state_.has_tabular = tabular_ != nullptr;
  state_.has_network = network_ != nullptr;
  state_.telemetry_drops = telemetry_out_.drops();
  state_.plant_ready = plant_->ready();
  status_.write(state_);
}

void ControlLoop::retire(const CommandBody& carrier) {
  if (!retired_out_.try_push(Command{carrier, 0})) {
    ++state_.rejected_commands;  // housekeeping has stalled: leak rather than free here
  }
}

void ControlLoop::set_mode(Mode mode) {
  if (state_.mode == Mode::kSafe && mode != Mode::kSafe) {
    ++state_.rejected_commands;  // latched until an explicit reset
    return;
  }
  if ((mode == Mode::kTabular && tabular_ == nullptr) ||
      (mode == Mode::kNetwork && network_ == nullptr) ||
      (mode != Mode::kIdle && mode != Mode::kSafe && !plant_->ready())) {
    ++state_.rejected_commands;
    return;
  }
  if (mode == Mode::kIdentify || mode == Mode::kAgent) {
    ++state_.rejected_commands;  // only cmd::StartIdentification or cmd::StartAgent enters it
    return;
  }
  if (mode == Mode::kLearn) {
    if (state_.mode == Mode::kIdentify) {
      ++state_.rejected_commands;
      return;
    }
    start_learning(cmd::StartLearning{config_.learn.trials});
    return;
  }
  if (state_.mode == Mode::kIdentify) {
    end_identification(IdentificationEnd::kStopped, Fault::kNone, false);  // `mode` follows
  }
  if (state_.mode == Mode::kLearn) {
    state_.trial = -1;
    placement_.end();
  }
  if (state_.mode == Mode::kAgent) {
    leave_agent(mode);
  }
  pid_.reset();
  lqr_.reset();
  if (network_ != nullptr) {
    network_->reset();  // a network on the observer starts its estimate again
  }
  lqr_.set_setpoint(state_.setpoint_m);  // a placement may have moved it
  state_.mode = mode;
}

void ControlLoop::enter_safe(Fault fault) {
  if (state_.mode == Mode::kLearn) {
    publish_q();  // what this session learned so far stays
  }
  if (state_.mode == Mode::kIdentify) {
    end_identification(fault == Fault::kEstop || fault == Fault::kModeSafe
                           ? IdentificationEnd::kStopped
                           : IdentificationEnd::kFaulted,
                       fault, false);
  }
  if (state_.mode == Mode::kAgent) {
    leave_agent(Mode::kSafe);
  }
  state_.trial = -1;
  placement_.end();
  state_.mode = Mode::kSafe;
  state_.fault = fault;
}

void ControlLoop::begin_trial() {
  // Table 2, step 4.i: "each trial starts with locating the ball randomly on the beam". The
  // simulation places it; on a rig the baseline carries it there, or a person does.
  const double x0 = starts_.uniform(config_.learn.start_min_m, config_.learn.start_max_m);
  const Placement how = config_.learn.placement;
  if (how == Placement::kAuto && plant_->place_ball(x0)) {
    placement_.placed_by_plant(x0);
    start_trial(x0);
  } else {
    placement_.begin(x0, how == Placement::kManual, state_.periods);
  }
}

void ControlLoop::start_trial(double position_m) {
  placement_.end();
  trial_start_m_ = position_m;
  estimator_.reset();
  learner_.begin_trial(schedule_from_ + state_.trial);
  state_.iteration = 0;
}

double ControlLoop::update_placement(const Observation& obs) {
  const BallPlacement::Step step = placement_.update(obs, state_.periods);
  if (step.placed) {
    start_trial(obs.position_m);  // the ball where it is: at rest at the start, or the person's
  }
  return step.angle_rad;
}

void ControlLoop::show_placement() {
  const PlacementStatus& p = placement_.status();
  state_.placement = p.state;
  state_.placement_attempt = p.attempt;
  state_.placement_target_m = p.target_m;
  state_.placement_elapsed_s = p.elapsed_s;
  state_.placement_levelled = p.levelled;
}

double ControlLoop::update_learning(const Observation& obs) {
  const double angle = learner_.step(obs);
  state_.iteration = learner_.iterations();
  sample_trial_ = state_.trial;  // the sample of a trial's last period belongs to that trial
  sample_iteration_ = state_.iteration;
  if (learner_.ended() == TrialEnd::kRunning) {
    return angle;
  }
  const TrialSummary summary{state_.trial, learner_.iterations(), learner_.ended(),
                             learner_.trial_return(), trial_start_m_};
  pending_summary_ = summary;  // pushed after this period's sample, so readers see it first
  have_pending_summary_ = true;
  const bool settled = learner_.ended() == TrialEnd::kSettled;
  state_.settled_trials += settled ? 1 : 0;
  state_.trials_settled_total += settled ? 1U : 0U;
  state_.trials_max_iterations_total += settled ? 0U : 1U;
  publish_q();
  if (++state_.trial >= session_trials_) {
    state_.trial = -1;
    ++state_.sessions_completed;
    state_.mode = Mode::kIdle;
    lqr_.set_setpoint(state_.setpoint_m);  // placements moved it
  } else {
    begin_trial();
  }
  return 0.0;
}

void ControlLoop::apply(const Command& command) {
  std::visit(
      Overloaded{
          [this](const cmd::SetMode& c) QBEAM_REQUIRES(rt::loop_thread) { set_mode(c.mode); },
          [this](const cmd::SetManualAngle& c) QBEAM_REQUIRES(rt::loop_thread) {
            state_.manual_angle_rad = std::clamp(c.angle_rad, -config_.plant.angle_limit_rad,
                                                 config_.plant.angle_limit_rad);
          },
          [this](const cmd::StartLearning& c)
              QBEAM_REQUIRES(rt::loop_thread) { start_learning(c); },
          [this](const cmd::StopLearning&) QBEAM_REQUIRES(rt::loop_thread) {
            if (state_.mode == Mode::kLearn) {
              state_.trial = -1;
              placement_.end();
              state_.mode = Mode::kIdle;
              lqr_.set_setpoint(state_.setpoint_m);
              publish_q();
            }
          },
          [this](const cmd::ContinueTrial&) QBEAM_REQUIRES(rt::loop_thread) {
            if (state_.mode != Mode::kLearn || !placement_.continue_requested(state_.periods)) {
              ++state_.rejected_commands;  // no placement waits for a person or is paused
            }
          },
          [this](const cmd::Estop& c) QBEAM_REQUIRES(rt::loop_thread) { enter_safe(c.reason); },
          [this](const cmd::ResetFault&) QBEAM_REQUIRES(rt::loop_thread) {
            if (state_.mode != Mode::kSafe) {
              return;
            }
            if (!plant_->reset_fault()) {
              ++state_.rejected_commands;  // the plant's fault persists (the link is still down)
              return;
            }
            state_.mode = Mode::kIdle;
            state_.fault = Fault::kNone;
          },
          [this](const cmd::InstallTabular& c) QBEAM_REQUIRES(rt::loop_thread) {
            if (tabular_ != nullptr) {
              retire(cmd::InstallTabular{tabular_});
            }
            tabular_ = c.controller;
          },
          [this](const cmd::InstallNetwork& c) QBEAM_REQUIRES(rt::loop_thread) {
            if (network_ != nullptr) {
              retire(cmd::InstallNetwork{network_});
            }
            network_ = c.controller;
          },
          [this](const cmd::ReplaceQ& c) QBEAM_REQUIRES(rt::loop_thread) { replace_q(c); },
          [this](const cmd::ResetQ&) QBEAM_REQUIRES(rt::loop_thread) {
            if (state_.mode == Mode::kLearn) {
              ++state_.rejected_commands;
              return;
            }
            agent_.reset();
            publish_q();
            // The tabular policy was Q's: it goes with it (the network, which may have been
            // uploaded, stays).
            if (tabular_ != nullptr) {
              retire(cmd::InstallTabular{tabular_});
              tabular_ = nullptr;
            }
            if (state_.mode == Mode::kTabular) {
              state_.mode = Mode::kIdle;
            }
          },
          [this](const cmd::SetSetpoint& c) QBEAM_REQUIRES(rt::loop_thread) {
            state_.setpoint_m = c.setpoint_m;
            pid_.set_setpoint(c.setpoint_m);
            lqr_.set_setpoint(c.setpoint_m);
          },
          [this](const cmd::StartIdentification& c)
              QBEAM_REQUIRES(rt::loop_thread) { start_identification(c.run); },
          [this](const cmd::StopIdentification&) QBEAM_REQUIRES(rt::loop_thread) {
            if (state_.mode == Mode::kIdentify) {
              end_identification(IdentificationEnd::kStopped);
            } else {
              ++state_.rejected_commands;
            }
          },
          [this](const cmd::StartAgent& c) QBEAM_REQUIRES(rt::loop_thread) { start_agent(c); },
          [this](const cmd::StopAgent&) QBEAM_REQUIRES(rt::loop_thread) {
            if (state_.mode == Mode::kAgent) {
              set_mode(plant_->ready() ? external_.fallback : Mode::kIdle);
            }
          },
      },
      command.body);
}

void ControlLoop::start_identification(IdentificationRun* run) {
  if (run == nullptr) {
    ++state_.rejected_commands;
    return;
  }
  if (state_.mode == Mode::kSafe || state_.mode == Mode::kLearn || state_.mode == Mode::kIdentify ||
      !plant_->ready() || run->periods() < 1) {
    ++state_.rejected_commands;
    run->end(IdentificationEnd::kRefused, state_.fault);
    retire(cmd::StartIdentification{run});
    return;
  }
  identification_ = run;
  before_identification_ = state_.mode;
  ++state_.identifications_started;
  state_.identification_rows = 0;
  state_.identification_periods = run->periods();
  state_.mode = Mode::kIdentify;
  plant_->set_period(run->params().period_s);
  set_wall_period(run->params().period_s);
}

void ControlLoop::end_identification(IdentificationEnd how, Fault fault, bool resume) {
  if (identification_ == nullptr) {
    return;
  }
  // A stopped or whole record gives the ball back to what held it before: that mode while its
  // controller is still installed, else the LQR, which is always there.
  Mode next = Mode::kIdle;
  if (resume) {
    next = before_identification_;
    if ((next == Mode::kTabular && tabular_ == nullptr) ||
        (next == Mode::kNetwork && network_ == nullptr)) {
      next = Mode::kLqr;
    }
    if (!plant_->ready()) {
      next = Mode::kIdle;
    }
  }
  identification_->end(how, fault, resume ? std::optional<Mode>(next) : std::nullopt);
  retire(cmd::StartIdentification{identification_});
  identification_ = nullptr;
  state_.mode = next;
  pid_.reset();
  lqr_.reset();
  if (network_ != nullptr) {
    network_->reset();
  }
  plant_->set_period(period_s_);
  set_wall_period(period_s_);
}

void ControlLoop::set_wall_period(double period_s) {
  const double wall_period_s = period_s * wall_per_plant_s_;
  period_ns_ = static_cast<std::int64_t>(std::llround(wall_period_s * 1e9));
  if (state_.wall_period_s > 0.0) {
    state_.wall_period_s = wall_period_s;  // 0 until run(): step() alone keeps no grid
  }
  publish_every_ = static_cast<std::uint64_t>(
      std::clamp(std::llround(kStatusInterval_s / wall_period_s), 1LL, 16LL));
  latency_every_ =
      static_cast<std::uint64_t>(std::max(std::llround(kLatencyInterval_s / wall_period_s), 1LL));
}

void ControlLoop::start_learning(const cmd::StartLearning& c) {
  if (state_.mode == Mode::kSafe || state_.mode == Mode::kIdentify || c.trials < 1 ||
      !plant_->ready()) {
    ++state_.rejected_commands;
    return;
  }
  if (c.seed != 0) {
    // The streams a seed names (the plant's is the one serve gives it at construction).
    starts_ = Rng(derive_seed(c.seed, 1));
    agent_.reseed(derive_seed(c.seed, 2));
    plant_->reseed(derive_seed(c.seed, 3));
  }
  learner_.set_limits(c.max_iterations > 0 ? c.max_iterations : learner_.max_iterations(),
                      c.settle_iterations > 0 ? c.settle_iterations : learner_.settle_iterations());
  state_.max_iterations = learner_.max_iterations();
  state_.settle_iterations = learner_.settle_iterations();
  ++state_.sessions_started;
  session_trials_ = c.trials;
  schedule_from_ = std::max(c.schedule_from, 0);
  state_.trials = c.trials;
  state_.trial = 0;
  state_.settled_trials = 0;
  placement_.end();
  state_.mode = Mode::kLearn;
  trial_pending_ = true;  // begun after this period's write (step())
}

void ControlLoop::replace_q(const cmd::ReplaceQ& c) {
  const auto& q = agent_.q();
  const bool fits =
      c.q != nullptr && c.q->rows() == q.rows() && c.q->cols() == q.cols() &&
      (c.visits == nullptr || (c.visits->rows() == q.rows() && c.visits->cols() == q.cols()));
  if (fits) {
    // Same shapes: Eigen copies in place.
    if (c.visits != nullptr) {
      agent_.load(*c.q, *c.visits);
    } else {
      agent_.set_q(*c.q);
    }
    publish_q();
  } else {
    ++state_.rejected_commands;
  }
  retire(c);
}

bool ControlLoop::apply_commands() {
  bool applied = false;
  while (auto command = commands_in_.try_pop()) {
    apply(*command);
    ++state_.applied_commands;
    state_.applied_ticket = command->ticket;
    applied = true;
  }
  return applied;
}

void ControlLoop::step() {
  // read → commands → update → write → telemetry. Commands come before the update so that an
  // e-stop (or any mode) posted during the sleep drives this period's write: the beam is levelled
  // within one period of the request.
  const Measurement measurement = plant_->read();
  const Fault plant_fault = plant_->fault();
  const bool faulted = plant_fault != Fault::kNone && state_.mode != Mode::kSafe;
  if (faulted) {
    enter_safe(plant_fault);  // the beam is levelled below, in this same period
  }
  bool applied = apply_commands() || faulted;
  const Observation obs = estimator_.update(measurement);
  double angle = 0.0;
  Mode mode = state_.mode;  // the period's, as its telemetry sample says
  const PlacementState placement_before = placement_.state();
  sample_trial_ = -1;
  sample_iteration_ = 0;
  switch (state_.mode) {
    case Mode::kIdle:
    case Mode::kSafe:
      break;
    case Mode::kLearn:
      // A session that started this period begins its first trial after this period's write:
      // the ball is placed then, and the next read observes it.
      angle = trial_pending_                                ? 0.0
              : placement_.state() != PlacementState::kNone ? update_placement(obs)
                                                            : update_learning(obs);
      break;
    case Mode::kTabular:
      angle = tabular_->update(obs, period_s_);
      break;
    case Mode::kNetwork:
      angle = network_->update(obs, period_s_);
      break;
    case Mode::kPid:
      angle = pid_.update(obs, period_s_);
      break;
    case Mode::kLqr:
      angle = lqr_.update(obs, period_s_);
      break;
    case Mode::kManual:
      angle = state_.manual_angle_rad;
      break;
    case Mode::kAgent:
      angle = update_agent(obs);
      mode = state_.mode;  // the fallback's, when it took over this period
      break;
    case Mode::kIdentify:
      if (identification_->full()) {
        // The period after the last row: levelled at the record's period, which ends with it.
        end_identification(IdentificationEnd::kCompleted);
        mode = state_.mode;
        applied = true;
      } else {
        angle = identification_->step(measurement, wakeup_late_ns_);
        state_.identification_rows = static_cast<std::int32_t>(identification_->rows());
      }
      break;
  }
  plant_->write(angle);
  if (trial_pending_) {
    trial_pending_ = false;
    if (state_.mode == Mode::kLearn) {
      begin_trial();
    }
  }

  state_.position_m = obs.position_m;
  state_.angle_rad = angle;
  const bool delivered = plant_->delivered();
  show_placement();
  applied = applied || delivered != state_.angle_delivered ||
            state_.placement != placement_before;  // readers see each placement step
  state_.angle_delivered = delivered;
  const double setpoint_m =
      mode == Mode::kPid || mode == Mode::kLqr ? state_.setpoint_m : config_.learn.setpoint_m;
  (void)telemetry_out_.try_push(TelemetrySample{sequence_++, obs.time_s, obs.position_m,
                                                obs.velocity_m_s, angle, setpoint_m, mode,
                                                sample_trial_, sample_iteration_});
  if (have_pending_summary_) {
    have_pending_summary_ = false;
    (void)trials_out_.try_push(pending_summary_);  // a full ring counts the drop
  }
  // A command's effect is visible at once; otherwise a snapshot about every 16 ms.
  if (++state_.periods % publish_every_ == 0 || applied) {
    publish_status();
  }
}

void ControlLoop::run(double wall_period_s) {
  const OnThread on_loop(rt::loop_thread);
  wall_per_plant_s_ = wall_period_s / period_s_;
  state_.wall_period_s = wall_period_s;
  set_wall_period(period_s_);
  std::int64_t deadline = monotonic_ns();
  while (!stop_.load(std::memory_order_acquire)) {
    if (lockstep()) {
      // The agent is the clock: a period per action, as fast as it acts.
      lockstep_once();
      deadline = monotonic_ns();
      heartbeat_ns_.store(deadline, std::memory_order_release);
      continue;
    }
    // An identification changes the grid from the period after the one that started or ended it.
    const std::int64_t period_ns = period_ns_;
    deadline += period_ns;
    const timespec wake_at = to_timespec(deadline);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &wake_at, nullptr) == EINTR) {
    }
    const std::int64_t woke = monotonic_ns();
    wakeup_late_ns_ = woke - deadline;
    latency_.wakeup.record(wakeup_late_ns_);
    step();
    const std::int64_t done = monotonic_ns();
    latency_.compute.record(done - woke);
    if (state_.periods % latency_every_ == 0) {
      latency_out_.write(latency_);
    }
    if (done - deadline > period_ns) {
      // Overrun: skip the periods already missed rather than running them in a burst.
      ++state_.overruns;
      const std::int64_t missed = (done - deadline) / period_ns;
      state_.missed_periods += static_cast<std::uint64_t>(missed);
      deadline += missed * period_ns;
    }
    heartbeat_ns_.store(done, std::memory_order_release);
  }
  publish_status();
  latency_out_.write(latency_);
}

}  // namespace qbeam::daemon
