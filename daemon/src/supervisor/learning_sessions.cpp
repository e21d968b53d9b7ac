#include "supervisor/learning_sessions.hpp"

#include <algorithm>
#include <optional>

#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/random.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {

std::string plant_not_ready_reason(const LoopHandle& loop) {
  if (loop.status().plant_ready) {
    return {};
  }
  const PlantHealth health = loop.plant().health();
  if (health.link != LinkState::kUp) {
    std::string why =
        "the rig's link is " + std::string(kLinkStateNames[static_cast<std::size_t>(health.link)]);
    if (!health.last_error.empty()) {
      why += " (" + health.last_error + ")";
    }
    return why;
  }
  if (!health.has_sample) {
    return "no sensor report has arrived yet";
  }
  return "the plant is not ready";
}

void refuse_unless_drivable(const LoopHandle& loop, const LoopStatus& status,
                            const std::atomic<bool>& closing, const std::string& what,
                            const std::string& doing) {
  if (status.mode == Mode::kSafe) {
    throw Refused(Refusal::kFaultLatched,
                  "the loop is in safe; POST /api/v1/fault/reset before " + doing);
  }
  if (const std::string why = plant_not_ready_reason(loop); !why.empty()) {
    throw Refused(Refusal::kPlantNotReady, what + " is refused: " + why);
  }
  if (closing.load()) {
    throw Refused(Refusal::kShuttingDown, "the daemon is shutting down; the beam is level");
  }
}

LearningSessions::LearningSessions(LoopHandle& loop, SessionLog& log, StateStore& store,
                                   NetworkSlot& network, ModelRefiner& refiner,
                                   RuntimeConfig& config, const std::atomic<bool>& closing)
    : loop_(loop),
      log_(log),
      store_(store),
      network_(network),
      refiner_(refiner),
      config_(config),
      closing_(closing),
      completed_seen_(loop.status().sessions_completed) {}

std::string network_fit_text(const PolicyNetwork& learned) {
  std::string text = "network fitted (RMSE " + fixed(learned.fit.rmse * kDegPerRad, 3) + " deg)";
  const RefineReport& r = learned.refine;
  if (r.cancelled) {
    text += "; its refinement was cut short by the shutdown: the fitted weights kept";
  } else if (r.generations > 0) {
    text += "; refined in " + std::to_string(r.episodes) + " simulated trials, validation return " +
            fixed(r.validation_return_before, 0) + " -> " + fixed(r.validation_return_after, 0) +
            (r.kept ? " (kept)" : " (not better: the fitted weights kept)");
  }
  return text;
}

std::uint64_t session_seed(std::uint64_t run_seed, std::uint64_t ordinal) {
  if (ordinal <= 1) {
    return std::max<std::uint64_t>(run_seed, 1);
  }
  return derive_run_seed(run_seed, 1000 + ordinal);
}

LearningSessions::~LearningSessions() {
  if (worker_.joinable()) {
    worker_.join();
  }
}

SessionRecord LearningSessions::start(const SessionRequest& request, Wait wait) {
  const MutexLock order(starts_);
  const auto learn = config_.read([](const ServeConfig& c) { return c.experiment.learn; });
  SessionRecord record;
  record.state = SessionState::kPending;
  record.trials = request.trials > 0 ? request.trials : learn.trials;
  record.max_iterations =
      request.max_iterations > 0 ? request.max_iterations : learn.max_iterations;
  record.settle_iterations =
      request.settle_iterations > 0 ? request.settle_iterations : learn.settle_iterations;
  const auto run_seed = config_.read([](const ServeConfig& c) { return c.experiment.run.seed; });
  record.started_at = utc_timestamp();
  record.round = request.round;
  record.restarts = request.restarts;
  record.rounds_trials = request.rounds_trials;
  record = log_.open(record, [&](const SessionRecord* last, SessionRecord& next) {
    const LoopStatus st = loop_.status();
    if (st.mode == Mode::kLearn || (last != nullptr && last->open())) {
      throw Refused(Refusal::kLearning, "a learning session is running; stop it first");
    }
    if (st.mode == Mode::kIdentify) {
      throw Refused(Refusal::kIdentifying,
                    "an identification is recording; POST /api/v1/identification/stop first");
    }
    refuse_unless_drivable(loop_, st, closing_, "learning", "learning");
    if (const PersistenceHealth health = store_.health(); !health.writable && request.save) {
      throw Refused(Refusal::kStateUnwritable,
                    "the state directory " + store_.dir().string() + " cannot be written (" +
                        health.last_error +
                        "): what this session learns would be lost at exit; fix the directory, "
                        "or send \"save\": false to learn without saving");
    }
    // No other session is open, so the loop's next session is this one.
    next.ordinal = static_cast<std::uint64_t>(st.sessions_started) + 1;
    next.completed_before = st.sessions_completed;
    next.seed = request.seed != 0
                    ? request.seed
                    : session_seed(static_cast<std::uint64_t>(run_seed), next.ordinal);
    if (request.fresh_q && loop_.post(cmd::ResetQ{}) == 0) {
      throw Refused(Refusal::kBusy, "the control loop's command queue is full; try again");
    }
    pending_ticket_ = loop_.post(cmd::StartLearning{next.trials, next.seed, next.max_iterations,
                                                    next.settle_iterations, request.schedule_from});
    if (pending_ticket_ == 0) {
      throw Refused(Refusal::kBusy, "the control loop's command queue is full; try again");
    }
  });
  if (wait == Wait::kNo) {
    return record;
  }
  const bool taken = loop_.wait_for([&](const LoopStatus& st) {
    return st.applied_ticket >= pending_ticket_ ||
           static_cast<std::uint64_t>(st.sessions_started) >= record.ordinal;
  });
  promote(loop_.status());
  const auto now = log_.last();
  if (!taken || !now || now->id != record.id || now->state == SessionState::kRejected) {
    log_.update_last([&](SessionRecord* s) {
      if (s == nullptr || s->id != record.id || s->state != SessionState::kPending) {
        return false;
      }
      s->state = SessionState::kRejected;  // not taken in time
      return true;
    });
    throw Refused(Refusal::kRejected, "the control loop did not start the session");
  }
  return *now;
}

void LearningSessions::promote(const LoopStatus& status) {
  std::string line;
  log_.update_last([&](SessionRecord* s) {
    if (s == nullptr || s->state != SessionState::kPending) {
      return false;
    }
    if (static_cast<std::uint64_t>(status.sessions_started) >= s->ordinal) {
      s->state = SessionState::kRunning;
      line = "learning session " + std::to_string(s->id) + ": " + std::to_string(s->trials) +
             " trials";
      return true;
    }
    if (status.applied_ticket >= pending_ticket_) {
      s->state = SessionState::kRejected;  // applied, and refused
      line = "learning session " + std::to_string(s->id) + " refused by the control loop";
      return true;
    }
    return false;
  });
  if (!line.empty()) {
    log(kLogInfo, line);
  }
}

void LearningSessions::follow(const LoopStatus& status) {
  promote(status);
  if (status.sessions_completed > completed_seen_) {
    completed_seen_ = status.sessions_completed;
    if (worker_.joinable()) {
      worker_.join();  // the previous session's: long done (a session runs between the two)
    }
    worker_ = std::thread([this, status] { finish(status); });
    return;
  }
  note_stopped(status);
}

void LearningSessions::record_trial(const TrialSummary& trial) {
  // Q first: the loop published it at the trial's end, before it pushed the summary; the records
  // that say the trial ended are written after it, so a crash never leaves a trial on record
  // whose updates are not on disk.
  save_learning();
  log_.record_trial(trial, loop_.status().trials);
}

void LearningSessions::save_learning() {
  store_.save_q_from(
      [this](Eigen::MatrixXd& q, Eigen::MatrixXi& visits) { loop_.read_q(q, visits); });
}

void LearningSessions::note_stopped(const LoopStatus& status) {
  const auto stopped_now = [&status](const SessionRecord* s) {
    if (s == nullptr || s->state != SessionState::kRunning) {
      return false;
    }
    const bool began = static_cast<std::uint64_t>(status.sessions_started) >= s->ordinal;
    return began && status.mode != Mode::kLearn && status.sessions_completed == s->completed_before;
  };
  if (const auto last = log_.last(); !stopped_now(last ? &*last : nullptr)) {
    return;
  }
  // The loop published Q when it left learning (a stop, a mode change, a fault): on disk before
  // the record says "stopped".
  save_learning();
  std::string line;
  log_.update_last([&](SessionRecord* s) {
    if (!stopped_now(s)) {
      return false;  // another thread recorded it meanwhile
    }
    s->state = SessionState::kStopped;  // a stop, a mode change, the emergency stop, a fault
    line = "learning session " + std::to_string(s->id) + " stopped after " +
           std::to_string(s->ended_trials) + " trials" +
           (status.fault != Fault::kNone
                ? " (" + std::string(kFaultNames[static_cast<std::size_t>(status.fault)]) + ")"
                : std::string());
    return true;
  });
  if (!line.empty()) {
    log(kLogInfo, line);
  }
}

void LearningSessions::finish(LoopStatus status) {
  Eigen::MatrixXd q;
  Eigen::MatrixXi visits;
  loop_.read_q(q, visits);
  if (refiner_.enabled()) {
    // learn.model: value iteration on the transition model estimated from every sample so far,
    // starting from the loop's Q; the refined table goes back into the loop.
    const int sweeps = refiner_.refine(q, visits);
    loop_.post(cmd::ReplaceQ{new Eigen::MatrixXd(q), nullptr});  // NOLINT: owned by the command
    log(kLogInfo, "model: value iteration on " + std::to_string(refiner_.samples()) + " samples, " +
                      std::to_string(sweeps) + " sweeps");
  }
  log(kLogInfo, "learning session done: " + std::to_string(status.settled_trials) + " of " +
                    std::to_string(status.trials) + " trials settled");
  if (const int trials = refinement_trials(loop_.config().net); trials > 0) {
    log(kLogInfo, "refining the network in " + std::to_string(trials) +
                      " simulated trials on the plant's model (net.refine_generations)");
  }
  const PolicyNetwork learned =
      install_learned(loop_, q, visits, [this] { return closing_.load(); });
  const Mlp& fitted = learned.network;
  log(kLogInfo, "policy installed; " + network_fit_text(learned));
  std::string document = api::network_to_json(fitted).dump();
  // What GET /network serves is set before the files are written (an fsync each): the loop shows
  // the network installed within a period, and GET must not answer 404 meanwhile.
  network_.set(fitted, document);
  store_.save_q(q, visits);
  store_.save_network(document);
  // The after-learning mode is queued before the session reads "completed" (under the log's
  // lock): a client that saw "completed" and then sets a mode queues its command behind this
  // one, never ahead of it.
  // A mode asked for since the session was started (its command's ticket is newer) holds: the
  // verdict is kept for status, and not applied, and no further round is learned.
  Mode after = gated_mode(q, visits, fitted, false);
  const auto last = log_.last();
  const SessionRecord current = last ? *last : SessionRecord{};
  const EndOfRound end = end_of_round(current, after);
  after = end.mode;
  // The verdict's line says what comes of it: the mode switched to (the other learned controller
  // when only it passed), the fallback, or another round of learning.
  if (const auto verdict = gate_.get(); verdict && verdict->session == current.id) {
    log(verdict->held_by_fallback() && !end.next_round ? kLogWarning : kLogInfo,
        verdict->summary(end.next_round
                             ? "learning goes on in round " + std::to_string(current.round + 1)
                             : std::string()));
  }
  std::optional<Mode> asked;
  log_.update_last([&](SessionRecord* s) {
    {
      const MutexLock order(asked_);
      if (asked_ticket_ > pending_ticket_) {
        asked = asked_mode_;
      } else if (!end.next_round) {
        loop_.post(cmd::SetMode{after});
      }
    }
    if (s == nullptr || s->state != SessionState::kRunning) {
      return false;
    }
    s->state = SessionState::kCompleted;
    s->outcome = asked ? "mode " + std::string(mode_name(*asked)) +
                             " was asked for during the session and holds; " + end.outcome
                       : end.outcome;
    return true;
  });
  if (!end.outcome.empty()) {
    log(kLogInfo, "learning session " + std::to_string(current.id) + ": " + end.outcome);
  }
  if (asked) {
    gate_.overridden(std::string(mode_name(*asked)));
    log(kLogInfo, "learning session's end: " + std::string(mode_name(after)) +
                      " not switched to, since mode " + std::string(mode_name(*asked)) +
                      " was asked for after the session started");
    return;
  }
  if (end.next_round) {
    start_next_round(current, end.fallback);
  }
}

LearningSessions::EndOfRound LearningSessions::end_of_round(const SessionRecord& current,
                                                            Mode gated) {
  EndOfRound end;
  end.mode = gated;
  const auto [learn, after_learning, fallback, gate_on] = config_.read([](const ServeConfig& c) {
    return std::tuple{c.experiment.learn, c.serve.after_learning, c.serve.gate_fallback,
                      c.serve.gate};
  });
  end.fallback = fallback;
  const auto verdict = gate_.get();
  if (!gate_on || !verdict || verdict->session != current.id ||
      (after_learning != Mode::kTabular && after_learning != Mode::kNetwork)) {
    return end;  // no gate at this end: what serve.after_learning says, as before
  }
  const int trials = current.rounds_trials + current.trials;
  const std::string so_far = std::to_string(current.round) + " round" +
                             (current.round == 1 ? "" : "s") + " (" + std::to_string(trials) +
                             " trials)";
  const GateTest* wanted = verdict->test_of(after_learning);
  const Mode other_mode = after_learning == Mode::kTabular ? Mode::kNetwork : Mode::kTabular;
  const GateTest* other = verdict->test_of(other_mode);
  const auto failed = [](const GateTest* t) {
    return t == nullptr
               ? std::string("no test")
               : t->controller + " settled from " + std::to_string(t->settled) + " of " +
                     std::to_string(t->starts) + " starts" +
                     (t->end_stops > 0 ? ", at an end stop from " + std::to_string(t->end_stops)
                                       : std::string());
  };
  if (wanted != nullptr && wanted->passed) {
    end.outcome = std::string(mode_name(after_learning)) + " drives after " + so_far +
                  ": it passed the gate from every start";
    return end;
  }
  if (learn.until != LearnUntil::kGate) {
    end.outcome =
        "trials settle during learning, and the gate tests from six starts: " + failed(wanted) +
        ", so " + std::string(mode_name(gated)) +
        " holds the ball (learn.until=gate learns on until a learned controller passes)";
    return end;
  }
  if (other != nullptr && other->passed) {
    end.mode = other_mode;
    gate_.chose(other_mode);
    end.outcome = std::string(mode_name(other_mode)) + " drives after " + so_far + ": " +
                  failed(wanted) + ", the " + std::string(mode_name(other_mode)) +
                  " controller passed the gate";
    return end;
  }
  if (current.round < learn.max_rounds && !closing_.load()) {
    end.next_round = true;
    const bool fresh = current.round % learn.restart_rounds == 0;
    end.outcome = "round " + std::to_string(current.round) + " of at most " +
                  std::to_string(learn.max_rounds) +
                  ": neither learned controller passed the gate (" + failed(wanted) + "; " +
                  failed(other) + "); learning goes on in round " +
                  std::to_string(current.round + 1) + (fresh ? " from a fresh Q" : "");
    return end;
  }
  end.outcome = "neither learned controller passed the gate in " + so_far +
                " (learn.max_rounds = " + std::to_string(learn.max_rounds) + "; " + failed(wanted) +
                "; " + failed(other) + "): the cap was reached and " +
                std::string(mode_name(gated)) +
                " holds the ball; try more rounds (learn.max_rounds), the fine preset (--preset "
                "fine) or an identification of the rig's model (POST /api/v1/identification)";
  return end;
}

void LearningSessions::start_next_round(const SessionRecord& current, Mode fallback) {
  const auto learn = config_.read([](const ServeConfig& c) { return c.experiment.learn; });
  SessionRequest next;
  next.trials = current.trials;
  next.max_iterations = later_max_iterations(learn, current.max_iterations);
  next.settle_iterations = current.settle_iterations;
  next.round = current.round + 1;
  next.fresh_q = current.round % learn.restart_rounds == 0;
  next.restarts = current.restarts + (next.fresh_q ? 1 : 0);
  next.rounds_trials = current.rounds_trials + current.trials;
  // Every round of one Q has the same trials, so this Q learned in (round − 1) mod
  // restart_rounds rounds before this one: as offline (core's experiment), exploration cools on.
  next.schedule_from = ((next.round - 1) % learn.restart_rounds) * current.trials;
  try {
    start(next, Wait::kNo);
  } catch (const Refused& refused) {
    loop_.post(cmd::SetMode{fallback});
    log(kLogWarning, "learning: round " + std::to_string(next.round) + " could not start (" +
                         refused.what() + "); " + std::string(mode_name(fallback)) +
                         " holds the ball");
  }
}

std::uint64_t LearningSessions::post_asked_mode(Mode mode,
                                                const std::function<std::uint64_t()>& post) {
  const MutexLock order(asked_);
  const std::uint64_t ticket = post();
  if (ticket != 0) {
    asked_ticket_ = ticket;
    asked_mode_ = mode;
  }
  return ticket;
}

bool LearningSessions::finishing() const {
  const auto last = log_.last();
  if (!last || last->state != SessionState::kRunning) {
    return false;
  }
  const LoopStatus st = loop_.status();
  return st.mode != Mode::kLearn && st.sessions_completed > last->completed_before;
}

Mode LearningSessions::gated_mode(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits,
                                  const Mlp& fitted, bool log_verdict) {
  const auto [after, gate, fallback] = config_.read([](const ServeConfig& c) {
    return std::tuple{c.serve.after_learning, c.serve.gate, c.serve.gate_fallback};
  });
  if (!gate || (after != Mode::kTabular && after != Mode::kNetwork)) {
    return after;
  }
  GateVerdict verdict;
  const auto last = log_.last();
  verdict.session = last ? last->id : 0;
  verdict.tests = run_gate(loop_.config(), extract_policy(loop_.space(), q, visits), fitted,
                           "learning session " + std::to_string(verdict.session));
  verdict.wanted = after;
  const GateTest* test = verdict.test_of(after);
  verdict.chosen = test != nullptr && test->passed ? after : fallback;
  if (log_verdict) {
    log(verdict.held_by_fallback() ? kLogWarning : kLogInfo, verdict.summary());
  }
  gate_.set(verdict);
  return verdict.chosen;
}

void LearningSessions::persist_all() {
  if (worker_.joinable()) {
    worker_.join();
  }
  save_learning();
  const std::string document = network_.document();
  log_.update_last([](SessionRecord* s) {
    if (s == nullptr || s->state != SessionState::kRunning) {
      return false;
    }
    s->state = SessionState::kStopped;
    return true;
  });
  if (!document.empty()) {
    store_.save_network(document);
  }
}

}  // namespace qbeam::daemon
