#pragma once
/// @file Identification in the running daemon (POST /api/v1/identification): the excitation
/// runs in the loop at its own period (mode identify), and when every period is recorded the
/// fit runs on a worker thread of its own, which writes the state directory's identification/
/// (profile.json, identification.json, .csv, .svg) as `qbeamd identify --serial` does. The
/// newest result is reloaded at start.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "loop/identification_run.hpp"
#include "loop/loop_handle.hpp"
#include "qbeam/core/thread_safety.hpp"
#include "supervisor/calibration_state.hpp"
#include "supervisor/refusal.hpp"
#include "supervisor/runtime_config.hpp"

namespace qbeam::daemon {

enum class IdentificationState : std::uint8_t {
  kNone,       ///< none since the state directory was made
  kRecording,  ///< the loop runs the excitation
  kFitting,    ///< the worker fits the record
  kCompleted,  ///< the fit is saved
  kStopped,    ///< stopped (or e-stopped) before the record was whole: nothing fitted
  kFaulted,    ///< the plant faulted during the record: nothing fitted
  kFailed,     ///< the fit could not be made or saved
};
inline constexpr std::array<std::string_view, 7> kIdentificationStateNames{
    "none", "recording", "fitting", "completed", "stopped", "faulted", "failed"};

/// What an identification is asked for; see ExcitationParams.
struct IdentificationRequest {
  double duration_s = 60.0;
  double period_s = 0.02;
  double amplitude_rad = 10.0 * kRadPerDeg;
  std::uint64_t seed = 0;  ///< 0: run.seed
};

class Identifications {
 public:
  /// On a rig, a fit that finds the linkage off corrects `calibration` (docs/API.md).
  Identifications(LoopHandle& loop, RuntimeConfig& config, CalibrationState& calibration,
                  std::filesystem::path state_dir, const std::atomic<bool>& closing);
  Identifications(const Identifications&) = delete;
  Identifications& operator=(const Identifications&) = delete;
  Identifications(Identifications&&) = delete;
  Identifications& operator=(Identifications&&) = delete;
  /// Waits for a fit under way.
  ~Identifications();

  /// Starts one; returns once the loop runs it. Throws Refused (a session, safe, the plant, one
  /// under way) naming why. Any thread.
  void start(const IdentificationRequest& request);
  /// The mode the loop went back to when the newest record ended; null before any, or when a
  /// mode, an e-stop or a fault ended it. Any thread.
  [[nodiscard]] nlohmann::json resumed_mode() const;
  /// Stops the recording under way; nothing is fitted. Throws Refused when none records.
  void stop();
  /// The newest identification: state, progress, and once completed the result (the document
  /// identification.json holds) and where it is saved. Any thread.
  [[nodiscard]] nlohmann::json describe() const;
  /// The newest completed identification's profile (what --plant-profile reads), if any.
  [[nodiscard]] std::optional<nlohmann::json> profile() const;
  [[nodiscard]] IdentificationState state() const;
  /// The loop handed the run back (housekeeping's thread): a whole record is fitted on the
  /// worker, anything else recorded as it ended.
  void ended(std::unique_ptr<IdentificationRun> run);

 private:
  void fit(std::unique_ptr<IdentificationRun> run);
  /// A rig's fit: its documents written with the linkage it found, and calibration.json
  /// corrected (and applied) when that is off; returns what it says of the linkage, or "".
  std::string fit_rig(const IdentRecord& record, const IdentificationResult& result,
                      const ExperimentConfig& config, nlohmann::json& doc);
  /// A start the loop refused: what was shown before it.
  void restore_if_recording();
  [[nodiscard]] std::filesystem::path dir() const { return state_dir_ / "identification"; }

  LoopHandle& loop_;
  RuntimeConfig& config_;
  CalibrationState& calibration_;
  const std::filesystem::path state_dir_;
  const std::atomic<bool>& closing_;
  Mutex starts_;         ///< orders start(): one is under way at a time
  mutable Mutex mutex_;  ///< guards what follows, never while waiting on the loop
  IdentificationState state_ QBEAM_GUARDED_BY(mutex_) = IdentificationState::kNone;
  IdentificationRequest request_ QBEAM_GUARDED_BY(mutex_);
  std::string started_at_ QBEAM_GUARDED_BY(mutex_);
  std::string ended_at_ QBEAM_GUARDED_BY(mutex_);
  /// The mode the loop went back to when the newest record ended (a stop or a whole record; not
  /// a mode asked for, an e-stop or a fault, which chose their own); empty before any.
  std::string resumed_mode_ QBEAM_GUARDED_BY(mutex_);
  std::string message_
      QBEAM_GUARDED_BY(mutex_);  ///< why it stopped, faulted or failed; the record's timing warning
  std::int64_t fit_started_ns_ QBEAM_GUARDED_BY(mutex_) = 0;
  nlohmann::json result_ QBEAM_GUARDED_BY(mutex_);  ///< identification.json, once completed
  /// The calibration the newest record was taken under: a rig's fit corrects this one, and only
  /// while it is still the one in use (a PUT /calibration since then spoils the record).
  CalibrationState::Versioned recorded_under_ QBEAM_GUARDED_BY(mutex_);
  struct Shown {
    IdentificationState state;
    IdentificationRequest request;
    std::string started_at;
    std::string ended_at;
    std::string message;
  };
  Shown before_ QBEAM_GUARDED_BY(mutex_){};  ///< what start() replaced, until the loop runs it
  std::thread worker_;
};

}  // namespace qbeam::daemon
