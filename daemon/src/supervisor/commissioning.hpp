#pragma once
/// @file Commissioning from the API (POST /api/v1/commissioning): the dashboard's one action for
/// `qbeamd commission`. The daemon hands the rig over: housekeeping sees the request, serve
/// levels the beam, stops the loop, saves what it holds and lets go of the port, and runs
/// `qbeamd commission` on it as a child process while the API stays up (writes are refused with
/// 409 commissioning; the e-stop and POST /commissioning/stop stop the child, which levels the
/// beam). Each line the command prints is kept here and shown; when it ends, the outcome is saved
/// (commissioning/last.json) and serve starts again on the state directory, so that a
/// commissioned rig is served on its model with the verified controller. This class is the
/// record of it; serve (serve/commission_handover) runs it.

#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

enum class CommissioningState : std::uint8_t {
  kNone,       ///< none in this state directory
  kStarting,   ///< asked for: the daemon is handing the rig over
  kRunning,    ///< `qbeamd commission` runs on the rig
  kCompleted,  ///< it commissioned the rig
  kFailed,     ///< a step failed (the last lines say which and why)
  kStopped,    ///< stopped (POST /commissioning/stop, the e-stop, or the daemon's SIGTERM)
};
inline constexpr std::array<std::string_view, 6> kCommissioningStateNames{
    "none", "starting", "running", "completed", "failed", "stopped"};

/// What a commissioning is asked for; `qbeamd commission`'s options of the same names.
struct CommissionRequest {
  std::optional<std::int64_t> seed;
  double duration_s = 60.0;
  int attempts = 3;
  std::string preset;  ///< empty: paper, then fine
  double hold_s = 60.0;
  /// End the daemon's running learning session first (the commissioning learns on its own).
  bool stop_learning = false;
};

class Commissioning {
 public:
  /// The newest outcome in `state_dir`/commissioning/last.json, if any, is shown until another.
  Commissioning(std::filesystem::path state_dir, bool rig);

  /// Any thread. Throws Refused: not a rig, one under way.
  void request(const CommissionRequest& request);
  /// serve's thread: the request to hand the rig over for, once.
  [[nodiscard]] std::optional<CommissionRequest> take_request();
  /// One is asked for or runs (starting or running).
  [[nodiscard]] bool under_way() const;
  /// The rig is handed over: one is under way, or this serve let go of the rig for one (its loop
  /// stays stopped until serve runs again, even once the command has ended).
  [[nodiscard]] bool handed_over() const { return released_.load() || under_way(); }
  /// serve's thread: the loop is stopped and the port closed for the commissioning.
  void released() { released_.store(true); }
  /// serve's thread: the command started.
  void running();
  /// The command's reader thread: one line it printed.
  void line(const std::string& text);
  /// Any thread: stop it (POST /commissioning/stop, the e-stop). Throws Refused when none runs.
  void ask_stop(const std::string& why);
  [[nodiscard]] bool stop_asked() const { return stop_asked_.load(); }
  /// serve's thread: it ended with `exit_status` (0 commissioned); saved in last.json.
  void ended(int exit_status);
  /// GET /commissioning.
  [[nodiscard]] nlohmann::json describe() const;
  [[nodiscard]] CommissioningState state() const;
  /// The step the command last began, 1-4; 0 before any.
  [[nodiscard]] int step() const;

  /// `qbeamd commission`'s arguments for `request` on this daemon's rig (its port, state
  /// directory, config file and --set keys).
  [[nodiscard]] static std::vector<std::string> command_args(
      const CommissionRequest& request, const std::string& serial, const std::string& state_dir,
      const std::string& config_file, const std::vector<std::string>& assignments);

 private:
  [[nodiscard]] std::filesystem::path last_file() const;
  void save(const std::string& text) const;
  [[nodiscard]] nlohmann::json describe_locked() const QBEAM_REQUIRES(mutex_);

  const std::filesystem::path state_dir_;
  const bool rig_;
  std::atomic<bool> stop_asked_{false};
  std::atomic<bool> released_{false};
  mutable Mutex mutex_;
  CommissioningState state_ QBEAM_GUARDED_BY(mutex_) = CommissioningState::kNone;
  std::optional<CommissionRequest> pending_ QBEAM_GUARDED_BY(mutex_);
  nlohmann::json request_ QBEAM_GUARDED_BY(mutex_);
  std::string started_at_ QBEAM_GUARDED_BY(mutex_);
  std::string ended_at_ QBEAM_GUARDED_BY(mutex_);
  std::string stopped_by_ QBEAM_GUARDED_BY(mutex_);
  int step_ QBEAM_GUARDED_BY(mutex_) = 0;  ///< the step the command last began, 1-4; 0 before
  std::optional<int> exit_status_ QBEAM_GUARDED_BY(mutex_);
  std::vector<std::string> lines_ QBEAM_GUARDED_BY(mutex_);
};

}  // namespace qbeam::daemon
