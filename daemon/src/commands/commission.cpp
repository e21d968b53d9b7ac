#include "commands/commission.hpp"

#include <pthread.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>
#include <thread>

#include "commands/api_client.hpp"
#include "commands/deploy.hpp"
#include "commands/experiment_report.hpp"
#include "commands/identify.hpp"
#include "common/atomic_file.hpp"
#include "common/blocked_signals.hpp"
#include "common/child_process.hpp"
#include "common/error.hpp"
#include "common/text_format.hpp"
#include "config/serve_config.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/experiment.hpp"
#include "qbeam/core/thread_safety.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using SteadyClock = std::chrono::steady_clock;

constexpr const char* kStepNames[] = {"", "identify", "learn", "deploy", "verify"};

/// A step failed: what the person reads. The beam is level by then (identification levels it,
/// the rig's daemon levels it when it stops).
constexpr std::string_view kNothingChanged = " and the earlier commissioning, if any, is unchanged";

Error step_failed(int step, const std::string& why) {
  return Error{"commission: step " + std::to_string(step) + " (" + kStepNames[step] +
                   ") failed: " + why + "; the beam is level" + std::string(kNothingChanged),
               1};
}

/// A step's failure after step 1 corrected calibration.json: the message says so
/// (run_commission_command, for every step).
Error with_left(const Error& e, const std::string& left) {
  std::string message = e.what();
  const auto at = message.rfind(kNothingChanged);
  if (at == std::string::npos || at + kNothingChanged.size() != message.size()) {
    return e;
  }
  message.replace(at, kNothingChanged.size(),
                  ", " + left + ", and the earlier commissioning, if any, is otherwise unchanged");
  return Error{message, e.exit_status()};
}

/// Step 4 failed: the learned controller did not hold the ball on the rig. Commission tries the
/// next preset then.
class VerifyFailed : public Error {
 public:
  explicit VerifyFailed(const std::string& why) : Error(step_failed(4, why).what(), 1), why_(why) {}
  [[nodiscard]] const std::string& why() const { return why_; }

 private:
  std::string why_;
};

double seconds_since(SteadyClock::time_point start) {
  return std::chrono::duration<double>(SteadyClock::now() - start).count();
}

/// `qbeamd serve` on the rig, this binary run again: started idle on a port of its own choosing,
/// its log kept (and shown when a step fails). SIGTERM when it goes out of scope, which levels
/// the beam; the kernel sends it too if this process dies first. Its pid is in g_rig_daemon
/// while it runs, for the signal watcher (StopOnSignal).
std::atomic<pid_t> g_rig_daemon{0};

class RigDaemon {
 public:
  RigDaemon(const std::vector<std::string>& args, double timeout_s) : child_(args, 40) {
    g_rig_daemon.store(child_.pid());
    constexpr std::string_view kApi = "API and dashboard on http://127.0.0.1:";
    const auto line =
        child_.wait_for_line(std::string(kApi), std::chrono::duration<double>(timeout_s));
    if (!line) {
      // No destructor runs for a constructor that throws: the daemon is stopped here.
      (void)stop();
      throw Error{"the rig's daemon did not start its API in " + fixed(timeout_s, 0) + " s:\n" +
                      child_.log(),
                  1};
    }
    port_ = std::atoi(line->c_str() + line->find(kApi) + kApi.size());
  }
  RigDaemon(const RigDaemon&) = delete;
  RigDaemon& operator=(const RigDaemon&) = delete;
  RigDaemon(RigDaemon&&) = delete;
  RigDaemon& operator=(RigDaemon&&) = delete;
  ~RigDaemon() { (void)stop(); }

  [[nodiscard]] std::string url() const { return "http://127.0.0.1:" + std::to_string(port_); }

  /// SIGTERM (the daemon levels the beam and saves what it holds), then its exit status; -1 when
  /// it had to be killed.
  int stop() {
    const int status = child_.stop();
    g_rig_daemon.store(0);
    return status;
  }

  [[nodiscard]] std::string log() const { return child_.log(); }

 private:
  ChildProcess child_;
  int port_ = -1;
};

/// From step 2 on, SIGTERM and SIGINT end the command this way: the rig's daemon, when one runs,
/// is stopped first (it levels the beam and lets go of the port, so that whatever started the
/// command can open it at once), then the command exits 1 saying so. In step 1 the excitation
/// takes them itself: it levels the beam and the step fails.
class StopOnSignal {
 public:
  StopOnSignal() : watcher_([this] { watch(); }) {}
  StopOnSignal(const StopOnSignal&) = delete;
  StopOnSignal& operator=(const StopOnSignal&) = delete;
  StopOnSignal(StopOnSignal&&) = delete;
  StopOnSignal& operator=(StopOnSignal&&) = delete;
  ~StopOnSignal() {
    done_.store(true);
    watcher_.join();
  }

 private:
  void watch() {
    while (!done_.load()) {
      if (signals_.wait(0.1) == 0) {
        continue;
      }
      if (const pid_t rig = g_rig_daemon.load(); rig > 0) {
        (void)kill(rig, SIGTERM);
        const auto deadline = SteadyClock::now() + std::chrono::seconds(20);
        while (waitpid(rig, nullptr, WNOHANG) == 0 && SteadyClock::now() < deadline) {
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
      }
      constexpr std::string_view kStopped =
          "commission: stopped by a signal; the beam is level and the earlier commissioning, if "
          "any, is unchanged\n";
      const ssize_t written = ::write(STDOUT_FILENO, kStopped.data(), kStopped.size());
      (void)written;
      _exit(1);
    }
  }

  const BlockedSignals signals_{SIGINT, SIGTERM};  // before the watcher starts: it inherits them
  std::atomic<bool> done_{false};
  std::thread watcher_;
};

/// One telemetry sample, as the verification judges it.
struct Reading {
  double t_s = 0.0;
  double position_cm = 0.0;
  std::string mode;
};

/// Every period's reading from the daemon's telemetry, from when it was made on.
class Readings {
 public:
  explicit Readings(ApiClient& api) : api_(api) {
    since_ = api_.get("telemetry?limit=1").at("newest").get<std::uint64_t>();
  }
  /// Polls until `done(readings so far)` or `timeout_s`; the readings since the call.
  std::vector<Reading> until(double timeout_s,
                             const std::function<bool(const std::vector<Reading>&)>& done) {
    std::vector<Reading> seen;
    const auto start = SteadyClock::now();
    while (seconds_since(start) < timeout_s) {
      const json page = api_.get("telemetry?since=" + std::to_string(since_) + "&limit=10000");
      for (const auto& sample : page.at("samples")) {
        since_ = sample.at("seq").get<std::uint64_t>();
        seen.push_back({sample.at("t_s").get<double>(), sample.at("position_cm").get<double>(),
                        sample.at("mode").get<std::string>()});
      }
      if (done(seen)) {
        return seen;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return seen;
  }

 private:
  ApiClient& api_;
  std::uint64_t since_ = 0;
};

/// The time from `from_t_s` to the first reading that begins a run of readings inside
/// [lo, hi] lasting `hold_s`, or nothing when there is none in `readings`.
std::optional<double> settled_at(const std::vector<Reading>& readings, double from_t_s, double lo,
                                 double hi, double hold_s) {
  std::optional<double> entered;
  for (const auto& r : readings) {
    if (r.t_s < from_t_s) {
      continue;
    }
    const bool inside = r.position_cm >= lo && r.position_cm <= hi;
    if (!inside) {
      entered.reset();
    } else if (!entered) {
      entered = r.t_s;
    }
    if (entered && r.t_s - *entered >= hold_s) {
      return *entered - from_t_s;
    }
  }
  return std::nullopt;
}

/// The verification's knock: the LQR carries the ball to `target_cm` and lets it rest; then
/// `mode` (the learned controller) takes it, and the time until it is in the goal state for
/// `settle_s`.
struct Knock {
  double target_cm = 0.0;
  double placed_cm = 0.0;
  double placing_s = 0.0;
  double settle_s = 0.0;
};

struct Verification {
  std::string mode;
  double goal_lo_cm = 0.0;
  double goal_hi_cm = 0.0;
  double settle_s = 3.0;  ///< inside the goal state this long counts as settled
  double rest_s = 1.0;    ///< the placement's rest
  double period_s = 0.02;
};

Knock knock(ApiClient& api, const Verification& v, double target_cm) {
  Knock k;
  k.target_cm = target_cm;
  Readings readings(api);
  api.put("mode", json{{"mode", "lqr"}, {"setpoint_cm", target_cm}}.dump());
  const double rest_s = std::max(v.rest_s, 3.0 * v.period_s);
  const auto start = SteadyClock::now();
  const auto placed = readings.until(30.0, [&](const std::vector<Reading>& seen) {
    if (seen.empty() || seen.back().t_s - seen.front().t_s < rest_s) {
      return false;
    }
    for (auto it = seen.rbegin(); it != seen.rend() && seen.back().t_s - it->t_s <= rest_s; ++it) {
      if (std::abs(it->position_cm - target_cm) > 1.5) {
        return false;
      }
    }
    return true;
  });
  k.placing_s = seconds_since(start);
  k.placed_cm = placed.empty() ? std::nan("") : placed.back().position_cm;
  if (placed.empty() || std::abs(k.placed_cm - target_cm) > 1.5) {
    throw step_failed(4, "the LQR did not bring the ball to rest at " + fixed(target_cm, 0) +
                             " cm in 30 s (the last reading: " + fixed(k.placed_cm, 1) + " cm)");
  }
  api.put("mode", json{{"mode", v.mode}}.dump());
  std::optional<double> released;
  std::optional<double> settle;
  const auto after = readings.until(60.0, [&](const std::vector<Reading>& seen) {
    for (const auto& r : seen) {
      if (!released && r.mode == v.mode) {
        released = r.t_s;
      }
    }
    if (released) {
      settle = settled_at(seen, *released, v.goal_lo_cm, v.goal_hi_cm, v.settle_s);
    }
    return settle.has_value();
  });
  if (!settle) {
    throw VerifyFailed(
        v.mode + " did not bring the ball from " + fixed(k.placed_cm, 1) +
        " cm into the goal state (" + fixed(v.goal_lo_cm, 0) + "-" + fixed(v.goal_hi_cm, 0) +
        " cm) for " + fixed(v.settle_s, 0) + " s within 60 s (the last reading: " +
        (after.empty() ? std::string("none") : fixed(after.back().position_cm, 1) + " cm") + ")");
  }
  k.settle_s = *settle;
  return k;
}

/// The hold: `hold_s` of the learned controller; the share of readings inside the goal state.
double hold(ApiClient& api, const Verification& v, double hold_s) {
  Readings readings(api);
  const auto seen = readings.until(hold_s, [&](const std::vector<Reading>& r) {
    return !r.empty() && r.back().t_s - r.front().t_s >= hold_s;
  });
  int inside = 0;
  for (const auto& r : seen) {
    if (r.mode != v.mode) {
      throw VerifyFailed("the daemon left " + v.mode + " for " + r.mode +
                         " while it held the ball (a fault or the gate's fallback)");
    }
    inside += r.position_cm >= v.goal_lo_cm && r.position_cm <= v.goal_hi_cm ? 1 : 0;
  }
  if (seen.empty()) {
    throw step_failed(4, "no telemetry from the rig's daemon while it held the ball");
  }
  return static_cast<double>(inside) / static_cast<double>(seen.size());
}

/// The learning on the profile: the serve configuration the rig's daemon will run (preset,
/// profile, the options' keys), learned until a controller passes the gate on it.
struct Learned {
  std::string preset;
  ExperimentResult result;
  double wall_s = 0.0;
};

/// The presets commission tries, in order: the one asked for, else the paper's, then the fine one
/// (position and velocity, 0.1 s) when the paper's controllers fail the gate or the rig.
std::vector<std::string> presets_to_try(const CommissionOptions& options) {
  return options.preset.empty() ? std::vector<std::string>{"paper", "fine"}
                                : std::vector<std::string>{options.preset};
}

/// Step 2 with one preset: nothing when no learned controller passed the gate on the profile.
std::optional<Learned> learn_on_profile(const CommissionOptions& options,
                                        const IdentifyCommandOptions& rig, const fs::path& profile,
                                        const std::string& preset, std::ostream& out) {
  ServeOptions serve = rig_serve_options(rig);
  serve.preset = preset;
  serve.plant_profile = profile.string();
  ExperimentConfig config = build_serve_config(serve).experiment;
  if (options.seed) {
    config.run.seed = *options.seed;
  }
  const auto start = SteadyClock::now();
  Learned learned{preset, run_experiment(config), 0.0};
  learned.wall_s = seconds_since(start);
  const LearningRounds& rounds = learned.result.rounds;
  const auto gate_text = [](const char* name, const GateResult& gate) {
    return std::string(name) + " settled from " + std::to_string(gate.settled) + " of " +
           std::to_string(gate.starts) + " starts" +
           (gate.end_stops > 0 ? ", at an end stop from " + std::to_string(gate.end_stops) : "");
  };
  const std::string gates =
      rounds.passed_by == "tabular" ? gate_text("tabular", rounds.tabular)
      : rounds.passed_by == "network"
          ? gate_text("network", rounds.network)
          : gate_text("tabular", rounds.tabular) + "; " + gate_text("network", rounds.network);
  out << "  preset " << preset << " (period " << shortest(config.learn.period_s) << " s): "
      << (rounds.passed_by.empty() ? "no learned controller passed" : rounds.passed_by + " passed")
      << " the gate on the profile (" << gates << ") after " << rounds.rounds << " rounds, "
      << rounds.trials << " trials (" << fixed(rounds.plant_s, 0) << " s of the rig's time), in "
      << fixed(learned.wall_s, 2) << " s\n"
      << std::flush;
  if (rounds.passed_by.empty()) {
    return std::nullopt;
  }
  return learned;
}

/// Copies `from` over `to` atomically, when it exists.
void copy_if_present(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  if (fs::exists(from, ec)) {
    write_file_atomically(to, read_text_file(from));
  }
}

void check_options(const CommissionOptions& options) {
  if (options.serial.empty()) {
    throw UsageError{"--serial: the rig's port is needed (e.g. /dev/qbeam-arduino)"};
  }
  if (!(options.duration_s >= kShortestRecordS && options.duration_s <= kLongestRecordS)) {
    throw UsageError{"--duration-s: " + shortest(options.duration_s) + " is outside [" +
                     shortest(kShortestRecordS) + ", " + shortest(kLongestRecordS) + "] s"};
  }
  if (!(options.attempts >= 1 && options.attempts <= 10)) {
    throw UsageError{"--attempts: " + std::to_string(options.attempts) + " is outside [1, 10]"};
  }
  if (!(options.hold_s >= 5.0 && options.hold_s <= 3600.0)) {
    throw UsageError{"--hold-s: " + shortest(options.hold_s) + " is outside [5, 3600] s"};
  }
  if (!options.preset.empty() && find_preset(options.preset) == nullptr) {
    throw UsageError{"--preset: '" + options.preset + "' is not a preset (qbeamd params)"};
  }
}

/// A linkage the fit found this far from the calibration's was recorded with a loop gain that
/// far off (the LQR's, the excitation's steps): corrected, the record is taken again. Nearer,
/// the record stands: the fit's gain is itself off by a few per cent on a light rig and by up to
/// a third on a sticky one, and a record again would move the ratio by that much at random
/// rather than closer (docs/MODEL.md, "The linkage").
constexpr double kRecordAgainGainShare = 0.25;
/// How many records a linkage that far off may take.
constexpr int kLinkageRecords = 3;

/// Step 1's records until one fits (options.attempts at most).
RigIdentification fitted_record(const CommissionOptions& options, const ServeConfig& rig,
                                int first_seed_offset, std::ostream& out) {
  RigIdentification id;
  for (int attempt = 1; attempt <= options.attempts; ++attempt) {
    ExcitationParams excitation;
    excitation.duration_s = options.duration_s;
    excitation.seed = static_cast<std::uint64_t>(rig.experiment.run.seed) +
                      static_cast<std::uint64_t>(first_seed_offset + attempt - 1);
    try {
      id = identify_rig(rig, excitation, out);
    } catch (const Error& e) {
      throw step_failed(1, e.what());
    }
    if (const char* uneven = uneven_record(id.rig.late_periods, id.rig.worst_late_s,
                                           id.rig.record.position_m.size(), id.rig.record.period_s);
        uneven != nullptr && id.poor.empty()) {
      id.poor = std::string("its periods were uneven (") + uneven + ")";
    }
    if (id.poor.empty()) {
      break;
    }
    out << "  record " << attempt << " of " << options.attempts << " refused: " << id.poor
        << (attempt < options.attempts ? "; taking it again\n" : "\n") << std::flush;
  }
  if (!id.poor.empty()) {
    throw step_failed(1, "no record of " + std::to_string(options.attempts) +
                             " fitted well (the last: " + id.poor + ")");
  }
  return id;
}

/// Where step 1 keeps the calibration it found before correcting the linkage.
fs::path calibration_kept_as(const ServeConfig& rig) {
  return fs::path(rig.state_dir) / "commissioning" / "calibration.before.json";
}

/// What step 1 left changed once it corrected the linkage, for a later failure's message.
std::string calibration_left(const ServeConfig& rig) {
  return (fs::path(rig.state_dir) / "calibration.json").string() +
         " holds the linkage the rig showed (the one before is " +
         calibration_kept_as(rig).string() + ": copy it back to undo)";
}

/// Step 1: records until one fits, saved in state/identification/; the linkage ratio and level
/// the fit found corrected in calibration.json (the first calibration kept in commissioning/),
/// and the record taken again while they were far off.
RigIdentification identify_step(const CommissionOptions& options, const ServeConfig& rig,
                                bool& corrected, std::ostream& out) {
  out << "step 1 of 4, identify: the ball to rest mid-beam, then " << fixed(options.duration_s, 0)
      << " s of excitation at 20 ms\n"
      << std::flush;
  const fs::path keep_as = calibration_kept_as(rig);
  RigIdentification id;
  // Set before any later record can fail: the failure's message then says what it left.
  corrected = false;
  for (int record = 1; record <= kLinkageRecords; ++record) {
    id = fitted_record(options, rig, (record - 1) * options.attempts, out);
    const bool far_off = std::abs(id.result.command_gain - 1.0) > kRecordAgainGainShare;
    // The first calibration is the one kept: a second correction must not overwrite it.
    save_corrected_linkage(id, rig, corrected ? std::nullopt : std::optional(keep_as), out);
    corrected = corrected || id.linkage.corrected;
    if (!far_off) {
      break;
    }
    if (record == kLinkageRecords) {
      throw step_failed(1, "the linkage still moved by more than " +
                               fixed(100.0 * kRecordAgainGainShare, 0) + " % after " +
                               std::to_string(kLinkageRecords) +
                               " records: is the linkage loose, or the ball slipping?");
    }
    out << "  the linkage was far from the calibration's: the record again with the corrected "
           "one\n"
        << std::flush;
  }
  const fs::path identified = fs::path(rig.state_dir) / "identification";
  write_identification(identified, id.rig.record, id.result, id.doc);
  out << "  fitted: residual " << fixed(id.doc.at("validation_rms_cm").get<double>(), 3)
      << " cm on the held-out quarter;";
  for (const auto& p : id.doc.at("parameters")) {
    if (p.at("excited").get<bool>()) {
      out << " " << p.at("key").get<std::string>() << " " << fixed(p.at("value").get<double>(), 3);
    }
  }
  out << "\n  profile: " << (identified / "profile.json").string() << "\n" << std::flush;
  return id;
}

/// `qbeamd serve` on the rig, as step 3 starts it: idle, on a port of its own choosing, its
/// state in `verify_dir`, with the learned preset, the profile and the learning's seed (the
/// daemon's gate then judges on the same evaluation stream as the learning's, core's gate_test,
/// so that it passes what the learning passed).
std::vector<std::string> rig_daemon_args(const CommissionOptions& options, const Learned& learned,
                                         const fs::path& verify_dir, const fs::path& profile) {
  std::vector<std::string> args{"serve",        "--plant",         "firmata",           "--serial",
                                options.serial, "--state-dir",     verify_dir.string(), "--preset",
                                learned.preset, "--plant-profile", profile.string(),    "--http",
                                "127.0.0.1:0"};
  if (!options.config_file.empty()) {
    args.insert(args.end(), {"--config", options.config_file});
  }
  for (const auto& assignment : options.assignments) {
    args.insert(args.end(), {"--set", assignment});
  }
  args.insert(args.end(), {"--set", "seed=" + std::to_string(learned.result.config.run.seed),
                           "--set", "serve.start_mode=idle", "--set", "serve.resume=false"});
  return args;
}

/// Step 4's figures.
struct Verified {
  std::vector<Knock> knocks;
  double inside = 0.0;        ///< share of the hold's readings in the goal state
  double first_held_s = 0.0;  ///< from the command's start to the first knock's settling
};

Verified verify_step(ApiClient& api, const Learned& learned, double hold_s,
                     SteadyClock::time_point start, std::ostream& out) {
  Verification v;
  v.mode = learned.result.rounds.passed_by;
  // The paper's goal state, the middle of five 8 cm levels, whatever grid the preset learned on
  // (the fine preset's goal state is a narrow bin).
  const ExperimentConfig& config = learned.result.config;
  const double setpoint_cm = config.learn.setpoint_m * kCmPerM;
  const double length_cm = config.plant.beam_length_m * kCmPerM;
  v.goal_lo_cm = setpoint_cm - 0.1 * length_cm;
  v.goal_hi_cm = setpoint_cm + 0.1 * length_cm;
  v.period_s = config.learn.period_s;
  out << "step 4 of 4, verify on the rig: " << v.mode << " from near each end into the goal state ("
      << fixed(v.goal_lo_cm, 0) << "-" << fixed(v.goal_hi_cm, 0) << " cm), then held "
      << fixed(hold_s, 0) << " s\n"
      << std::flush;
  Verified verified;
  for (const double target : {0.125 * length_cm, 0.875 * length_cm}) {
    verified.knocks.push_back(knock(api, v, target));
    const Knock& k = verified.knocks.back();
    if (verified.knocks.size() == 1) {
      verified.first_held_s = seconds_since(start);
    }
    out << "  from " << fixed(k.placed_cm, 1) << " cm (placed by the LQR in "
        << fixed(k.placing_s, 1) << " s): in the goal state after " << fixed(k.settle_s, 1)
        << " s\n"
        << std::flush;
  }
  verified.inside = hold(api, v, hold_s);
  out << "  held " << fixed(hold_s, 0) << " s: " << fixed(100.0 * verified.inside, 1)
      << " % of the readings inside the goal state\n";
  if (verified.inside < 0.9) {
    throw VerifyFailed("the ball was inside the goal state for " +
                       fixed(100.0 * verified.inside, 1) + " % of the hold, under 90 %");
  }
  return verified;
}

/// commissioning/serve.json: what the rig's daemon runs from now on, and every figure.
json commissioned_report(const Learned& learned, const RigIdentification& id,
                         const Verified& verified, double deployed_s, double total_s) {
  json report{
      {"preset", learned.preset},
      {"seed", learned.result.config.run.seed},
      {"profile", id.doc.at("profile")},  // what identification/profile.json was written from
      {"mode", learned.result.rounds.passed_by},
      {"identification",
       {{"validation_rms_cm", id.doc.at("validation_rms_cm")},
        {"centring_s", id.rig.centring_s},
        {"linkage", id.doc.at("linkage")}}},
      {"learning",
       {{"rounds", learned.result.rounds.rounds},
        {"trials", learned.result.rounds.trials},
        {"wall_s", learned.wall_s}}},
      {"verification", json::array()},
      {"held_fraction", verified.inside},
      {"held_after_s", verified.first_held_s},
      {"deployed_after_s", deployed_s},
      {"total_s", total_s}};
  for (const auto& k : verified.knocks) {
    report["verification"].push_back(
        {{"placed_cm", k.placed_cm}, {"placing_s", k.placing_s}, {"settle_s", k.settle_s}});
  }
  return report;
}

/// What one preset's learning did on the rig: deployed into the rig's daemon and verified.
struct Deployed {
  Verified verified;
  double deployed_s = 0.0;  ///< from the command's start to the controller installed
};

/// Steps 3 and 4 for what `learned` learned: the rig's daemon started on the port (its state in
/// `verify_dir`, so that a failed verification leaves the state directory's alone), the table and
/// network put in, the verification, the daemon stopped (the beam level). Throws VerifyFailed
/// when the learned controller did not hold the ball, Error (step 3 or 4) for anything else.
Deployed deploy_and_verify(const CommissionOptions& options, const ServeConfig& rig,
                           const Learned& learned, const fs::path& dir, const fs::path& profile,
                           SteadyClock::time_point start, std::ostream& out) {
  const fs::path verify_dir = dir / "verify";
  std::error_code ec;
  fs::remove_all(verify_dir, ec);
  fs::create_directories(verify_dir, ec);
  write_outputs(learned.result, dir / "learned");
  copy_if_present(fs::path(rig.state_dir) / "calibration.json", verify_dir / "calibration.json");
  out << "step 3 of 4, deploy: qbeamd serve on " << options.serial << " with preset "
      << learned.preset << " and the profile\n"
      << std::flush;
  std::optional<RigDaemon> daemon;
  try {
    daemon.emplace(rig_daemon_args(options, learned, verify_dir, profile), 30.0);
  } catch (const Error& e) {
    throw step_failed(3, e.what());
  }
  const std::string said = "\n  the rig's daemon said:\n";
  ApiClient api(daemon->url(), 60.0, rig.token);
  Deployed out_of;
  try {
    const double link_timeout_s = rig.rig.banner_timeout_s + 15.0;
    const auto linking = SteadyClock::now();
    try {
      while (!api.get("status").value("plant_ready", false)) {
        if (seconds_since(linking) > link_timeout_s) {
          throw step_failed(3, "the rig did not come up in " + fixed(link_timeout_s, 0) + " s");
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    } catch (const ApiRefused& e) {
      throw step_failed(3, e.what());
    }
    DeployOptions deploy;
    deploy.from_dir = (dir / "learned").string();
    deploy.to_url = daemon->url();
    deploy.mode = "none";
    deploy.timeout_s = 120.0;
    std::ostringstream deployed;
    try {
      (void)run_deploy_command(deploy, deployed);
    } catch (const Error& e) {
      throw step_failed(3, e.what());
    }
    std::istringstream lines(deployed.str());
    for (std::string line; std::getline(lines, line);) {
      out << "  " << line << "\n";
    }
    out_of.deployed_s = seconds_since(start);
    try {
      out_of.verified = verify_step(api, learned, options.hold_s, start, out);
    } catch (const ApiRefused& e) {
      throw step_failed(4, e.what());
    }
  } catch (const VerifyFailed& e) {
    const std::string log = daemon->log();
    daemon->stop();
    throw VerifyFailed(e.why() + said + log);
  } catch (const Error& e) {
    const std::string log = daemon->log();
    daemon->stop();
    throw Error{std::string(e.what()) + said + log, 1};
  }
  const int stopped = daemon->stop();
  if (stopped != 0) {
    throw step_failed(4, "the rig's daemon exited with status " + std::to_string(stopped) +
                             " when stopped:\n" + daemon->log());
  }
  return out_of;
}

/// Steps 2-4, then the commissioned state: what run_commission_command does after step 1.
int learn_deploy_and_verify(const CommissionOptions& options,
                            const IdentifyCommandOptions& identify, const ServeConfig& rig,
                            const RigIdentification& id, SteadyClock::time_point start,
                            std::ostream& out) {
  const fs::path state = rig.state_dir;
  const fs::path dir = state / "commissioning";
  const fs::path profile = state / "identification" / "profile.json";
  const StopOnSignal stop_on_signal;

  // 2-4 for each preset in turn, until what one learned holds the ball on the rig.
  std::optional<Learned> learned;
  Deployed deployed;
  std::string why = "no preset learned a controller that passes the gate on the rig's profile";
  int failed_step = 2;
  const std::vector<std::string> presets = presets_to_try(options);
  for (std::size_t i = 0; i < presets.size(); ++i) {
    out << "step 2 of 4, learn in simulation on the profile until a controller passes the gate\n"
        << std::flush;
    learned = learn_on_profile(options, identify, profile, presets[i], out);
    if (!learned) {
      continue;
    }
    try {
      deployed = deploy_and_verify(options, rig, *learned, dir, profile, start, out);
      break;
    } catch (const VerifyFailed& e) {
      why = e.why();
      failed_step = 4;
      learned.reset();
      if (i + 1 < presets.size()) {
        out << "  what preset " << presets[i] << " learned did not hold the ball on the rig ("
            << why.substr(0, why.find('\n')) << "); learning with preset " << presets[i + 1] << "\n"
            << std::flush;
      }
    }
  }
  if (!learned) {
    throw step_failed(failed_step, why + " (the profile is kept in " + profile.string() + ")");
  }

  // Commissioned: what was learned and verified becomes the state directory's, and its serve
  // configuration the rig's daemon's.
  for (const char* file : {"q.json", "network.json"}) {
    copy_if_present(dir / "verify" / file, state / file);
  }
  write_file_atomically(commissioned_file(state.string()),
                        commissioned_report(*learned, id, deployed.verified, deployed.deployed_s,
                                            seconds_since(start))
                                .dump(2) +
                            "\n");
  out << "commissioned in " << fixed(seconds_since(start), 0) << " s (the ball first held after "
      << fixed(deployed.verified.first_held_s, 0)
      << " s): " << commissioned_file(state.string()).string()
      << "\n  qbeamd serve --plant firmata --serial " << options.serial << " --state-dir "
      << state.string() << " now runs preset " << learned->preset
      << " on the rig's model (the gate, the fallback and placement) and resumes with the "
      << learned->result.rounds.passed_by << " controller\n";
  return 0;
}

}  // namespace

int run_commission_command(const CommissionOptions& options, std::ostream& out) {
  check_options(options);
  std::signal(SIGPIPE, SIG_IGN);  // a daemon that hangs up mid-answer is an error, not an end
  const auto start = SteadyClock::now();
  IdentifyCommandOptions identify;
  identify.serial = options.serial;
  identify.config_file = options.config_file;
  identify.state_dir = options.state_dir;
  identify.assignments = options.assignments;
  identify.seed = options.seed;
  const ServeConfig rig = serve_config_for_rig(identify);
  const fs::path state = rig.state_dir;
  out << "commission: the rig on " << options.serial << ", state in " << state.string()
      << "; nobody needs to touch it from here\n";

  // 1. Identify, until a record fits; then 2-4. A failure after step 1 corrected the calibration
  // says so, whichever step failed.
  bool corrected = false;
  try {
    const RigIdentification id = identify_step(options, rig, corrected, out);
    return learn_deploy_and_verify(options, identify, rig, id, start, out);
  } catch (const Error& e) {
    if (corrected) {
      throw with_left(e, calibration_left(rig));
    }
    throw;
  }
}

}  // namespace qbeam::daemon
