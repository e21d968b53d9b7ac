#pragma once
/// @file The housekeeping tick, every 10 ms on serve's main thread: drain the loop's rings into
/// the telemetry history, the trial logs and the model refiner; free what the loop retired (an
/// identification it ended goes to Identifications);
/// follow the learning session; start the mode asked for at start; feed sd_notify; log faults
/// and progress. It never waits on the loop, and runs nothing long (the session worker does).

#include <cstdint>
#include <optional>
#include <string>

#include "loop/loop_handle.hpp"
#include "supervisor/identifications.hpp"
#include "supervisor/learning_sessions.hpp"
#include "supervisor/model_refiner.hpp"
#include "supervisor/runtime_config.hpp"
#include "supervisor/sd_notifier.hpp"
#include "supervisor/session_log.hpp"
#include "supervisor/state_store.hpp"
#include "supervisor/telemetry_history.hpp"

namespace qbeam::daemon {

class Housekeeping {
 public:
  Housekeeping(LoopHandle& loop, TelemetryHistory& history, SessionLog& log,
               LearningSessions& sessions, Identifications& identifications, ModelRefiner& refiner,
               StateStore& store, RuntimeConfig& config)
      : loop_(loop),
        history_(history),
        log_(log),
        sessions_(sessions),
        identifications_(identifications),
        refiner_(refiner),
        store_(store),
        config_(config) {}

  void tick(std::int64_t now_ns, double wall_period_s);
  /// Enters `mode` (learn: a session of learn.trials) at the first tick the plant is ready.
  void start_when_ready(Mode mode) { pending_start_ = mode; }

 private:
  void drain();
  void start_pending(const LoopStatus& status);
  [[nodiscard]] std::string status_line(const LoopStatus& status) const;
  /// A placement that paused (and whether the baseline let the ball reach an end stop), or went
  /// on again, said in the log once.
  void log_placement(const LoopStatus& status);

  LoopHandle& loop_;
  TelemetryHistory& history_;
  SessionLog& log_;
  LearningSessions& sessions_;
  Identifications& identifications_;
  ModelRefiner& refiner_;
  StateStore& store_;
  RuntimeConfig& config_;
  SdNotifier notifier_;
  std::vector<TelemetrySample> samples_;
  Fault last_fault_ = Fault::kNone;
  std::optional<Mode> pending_start_;
  bool waiting_logged_ = false;
  std::int64_t last_progress_ns_ = 0;
  PlacementState last_placement_ = PlacementState::kNone;
  bool last_levelled_ = false;
};

}  // namespace qbeam::daemon
