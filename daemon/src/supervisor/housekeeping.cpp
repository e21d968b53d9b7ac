#include "supervisor/housekeeping.hpp"

#include "common/log.hpp"
#include "common/text_format.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {

void Housekeeping::drain() {
  // Trial ends first, then the samples: the loop pushes a trial's end after its last sample, so
  // every sample of the trials taken here is in the telemetry ring by now.
  std::vector<TrialSummary> ended;
  while (auto trial = loop_.pop_trial()) {
    ended.push_back(*trial);
  }
  samples_.clear();
  while (auto sample = loop_.pop_telemetry()) {
    samples_.push_back(*sample);
  }
  for (const auto& s : samples_) {
    if (s.mode == Mode::kLearn && s.trial >= 0) {
      refiner_.record(s);
    }
  }
  log_.add_samples(samples_);
  const int capacity = config_.read([](const ServeConfig& c) { return c.serve.history_samples; });
  history_.append(samples_, static_cast<std::size_t>(capacity));
  for (const auto& trial : ended) {
    sessions_.record_trial(trial);
  }
}

void Housekeeping::tick(std::int64_t now, double wall_period_s) {
  drain();
  loop_.free_retired(
      [this](std::unique_ptr<IdentificationRun> run) { identifications_.ended(std::move(run)); });
  const LoopStatus status = loop_.status();
  drain();  // a trial that ended just before this snapshot is in the rings now: record it first
  sessions_.follow(status);
  notifier_.tick(now, loop_.heartbeat_ns(), wall_period_s, status_line(status));
  if (pending_start_) {
    start_pending(status);
  }
  if (status.fault != last_fault_) {
    last_fault_ = status.fault;
    if (status.fault != Fault::kNone) {
      log(kLogWarning,
          "fault: " + std::string(kFaultNames[static_cast<std::size_t>(status.fault)]) +
              ": beam levelled, safe latched until POST /api/v1/fault/reset");
    } else {
      log(kLogInfo, "fault reset: the loop is idle");
    }
  }
  if (status.placement != last_placement_ || status.placement_levelled != last_levelled_) {
    log_placement(status);
  }
  if (status.mode == Mode::kLearn && now - last_progress_ns_ > 10'000'000'000) {
    last_progress_ns_ = now;
    log(kLogInfo, "learning: trial " + std::to_string(status.trial + 1) + " of " +
                      std::to_string(status.trials) + ", iteration " +
                      std::to_string(status.iteration) + " of " +
                      std::to_string(status.max_iterations) + ", " +
                      std::to_string(status.settled_trials) + " settled so far");
  }
}

void Housekeeping::log_placement(const LoopStatus& status) {
  const bool paused = status.placement == PlacementState::kPaused;
  if (paused && (last_placement_ != PlacementState::kPaused || status.placement_levelled)) {
    const std::string target = fixed(status.placement_target_m * kCmPerM, 1) + " cm";
    log(kLogWarning,
        "learning paused before trial " + std::to_string(status.trial + 1) + ": the ball did " +
            "not come to rest at " + target + " in " + std::to_string(status.placement_attempt) +
            " attempts; " +
            (status.placement_levelled
                 ? "the baseline does not hold this rig (it let the ball reach an end stop), so "
                   "the beam is level"
                 : "the baseline holds it near the start") +
            "; POST /api/v1/trials/continue tries again");
  } else if (last_placement_ == PlacementState::kPaused && !paused) {
    log(kLogInfo, "learning: the placement goes on");
  }
  last_placement_ = status.placement;
  last_levelled_ = status.placement_levelled;
}

std::string Housekeeping::status_line(const LoopStatus& status) const {
  std::string line = "mode " + std::string(mode_name(status.mode));
  const PersistenceHealth health = store_.health();
  if (!health.unsaved.empty()) {
    std::string items;
    for (const auto& item : health.unsaved) {
      items += (items.empty() ? "" : ", ") + item;
    }
    line += "; not saving " + items + ": " + health.last_error;
  } else if (!health.writable) {
    line += "; the state directory is not writable: nothing learned is saved";
  }
  return line;
}

void Housekeeping::start_pending(const LoopStatus& status) {
  const Mode mode = *pending_start_;
  if (mode == Mode::kIdle) {
    pending_start_.reset();
    return;
  }
  if (!status.plant_ready) {
    if (!waiting_logged_) {
      waiting_logged_ = true;
      log(kLogInfo, "waiting for the plant before entering " + std::string(mode_name(mode)));
    }
    return;
  }
  if (mode != Mode::kLearn) {
    pending_start_.reset();
    loop_.post(cmd::SetMode{mode});
    return;
  }
  try {
    // Not waited for here: the next ticks record whether the loop ran it.
    sessions_.start(SessionRequest{}, LearningSessions::Wait::kNo);
  } catch (const Refused& refused) {
    if (refused.reason() == Refusal::kPlantNotReady) {
      return;  // the link went down again in between: still waiting
    }
    log(kLogErr, std::string("cannot start learning: ") + refused.what());
  }
  pending_start_.reset();
}

}  // namespace qbeam::daemon
