#pragma once
/// @file What `qbeamd serve` runs with: the serve.* keys, and the configuration built from the
/// defaults, a preset, the config file and the command line.

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "common/mode.hpp"
#include "plant/firmata/rig_params.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/experiment_config.hpp"

namespace qbeam::daemon {

// clang-format off
#define QBEAM_SERVE_PARAMS(X) \
  X(double, sim_speed, "sim_speed", "", 1.0, 1.0, 0.01, 10000.0, \
    "Plant time runs this many times faster than the wall clock (the simulated plant only).") \
  X(int, rt_priority, "rt_priority", "", 1.0, 80.0, 1.0, 99.0, \
    "SCHED_FIFO priority of the control thread.") \
  X(int, cpu, "cpu", "", 1.0, -1.0, -1.0, 1023.0, \
    "CPU the control thread is pinned to, and every other thread of the daemon kept off; -1 = any.") \
  X(bool, lock_memory, "lock_memory", "", 1.0, 1.0, 0.0, 1.0, \
    "mlockall: what is mapped at start populated and locked, later mappings locked as touched (MCL_ONFAULT); the loop never page-faults.") \
  X(Mode, start_mode, "start_mode", "", 1.0, 1.0, 0.0, 7.0, \
    "Mode at start: learn runs a session of learn.trials trials (Q carried over from the state directory).") \
  X(bool, resume, "resume", "", 1.0, 1.0, 0.0, 1.0, \
    "With start_mode learn: when the state directory holds what was learned (Q and a network), start in after_learning with it instead of learning again.") \
  X(Mode, after_learning, "after_learning", "", 1.0, 3.0, 0.0, 7.0, \
    "Mode once a learning session ends and its policy and network are installed (if it passes serve.gate).") \
  X(bool, gate, "gate", "", 1.0, 1.0, 0.0, 1.0, \
    "At a session's end, test the learned tabular and network controllers on the plant model from the standard starts (2, 5, 10, 30, 35, 38 cm of 40); one that does not settle and hold from every start, or hits an end stop, is installed but not switched to.") \
  X(Mode, gate_fallback, "gate_fallback", "", 1.0, 5.0, 0.0, 7.0, \
    "Mode that holds the ball when the after_learning controller fails the gate.") \
  X(double, duration_s, "duration_s", "s", 1.0, 0.0, 0.0, 1e9, \
    "Stop by itself after this long (wall clock); 0 = run until SIGTERM or SIGINT.") \
  X(int, history_samples, "history_samples", "", 1.0, 30000.0, 100.0, 10000000.0, \
    "Telemetry samples kept in memory by the housekeeping thread.") \
  X(int, http_streams, "http_streams", "", 1.0, 4.0, 1.0, 64.0, \
    "Telemetry event streams open at once; more get 503. Each holds a server thread of its own.") \
  X(int, http_workers, "http_workers", "", 1.0, 8.0, 1.0, 256.0, \
    "Server threads kept ready for requests, besides those of the streams.") \
  X(int, http_connections, "http_connections", "", 1.0, 64.0, 1.0, 4096.0, \
    "Connections served at once: a thread each, added when all are busy and ended after 30 s idle; more wait.") \
  X(double, sim_stall_after_s, "sim_stall_after_s", "s", 1.0, 0.0, 0.0, 1e9, \
    "Fault injection on the simulated plant: one read blocks after this long, stalling the loop (0 = never).") \
  X(double, sim_stall_s, "sim_stall_s", "s", 1.0, 5.0, 0.0, 3600.0, \
    "How long that read blocks.") \
  X(int, cpu_dma_latency_us, "cpu_dma_latency_us", "us", 1.0, 0.0, -1.0, 100000.0, \
    "PM QoS: hold /dev/cpu_dma_latency at this bound while the daemon runs, as cyclictest does, so idle CPUs never take slow idle states; -1 = off.") \
  X(bool, state_required, "state_required", "", 1.0, 0.0, 0.0, 1.0, \
    "Refuse to start when the state directory cannot be written (else: run, but refuse learning sessions that would be lost).") \
  X(int, trial_logs_keep, "trial_logs_keep", "", 1.0, 3000.0, 0.0, 100000000.0, \
    "Trial logs (trials/*.csv, about 34 KB per 1000-iteration trial) kept in the state directory: the oldest beyond this many are deleted as new ones are written (their index rows stay); 0 = keep all.") \
  X(double, state_reserve_bytes, "state_reserve_kb", "KiB", 1024.0, 1024.0, 0.0, 1048576.0, \
    "Free space on the state directory's filesystem kept for Q and the network: trial logs pause below it.")
// clang-format on

// The external agent (docs/AGENTS.md): agent.* keys, members of ServeParams.
// clang-format off
#define QBEAM_AGENT_PARAMS(X) \
  X(int, agent_deadline_misses, "deadline_misses", "", 1.0, 5.0, 1.0, 100000.0, \
    "An agent on the real clock: after this many periods of an episode in a row without an action, its fallback takes the ball.") \
  X(Mode, agent_fallback, "fallback", "", 1.0, 5.0, 0.0, 7.0, \
    "What holds the ball when an agent misses its deadlines or leaves: lqr, pid or idle (level).")
// clang-format on

struct ServeParams {
  QBEAM_SERVE_PARAMS(QBEAM_PARAM_MEMBER)
  QBEAM_AGENT_PARAMS(QBEAM_PARAM_MEMBER)
};

/// The serial link thread's SCHED_FIFO priority: just below the control (or recording) thread's,
/// so a report is read as soon as the loop is not running, and never instead of it.
inline int link_priority(const ServeParams& serve) { return std::max(1, serve.rt_priority - 1); }

/// Everything `serve` runs with.
struct ServeConfig {
  std::string preset = "paper";
  std::string state_dir;  ///< empty: $STATE_DIRECTORY, else ./state
  ExperimentConfig experiment;
  ServeParams serve;
  RigParams rig;
  PlantKind plant = PlantKind::kSim;  ///< sim, or firmata (the rig on `serial`)
  std::string serial;                 ///< the rig's port, e.g. /dev/ttyACM0 or /dev/qbeam-arduino
  std::string
      commissioned;  ///< the commissioned rig's file whose preset and profile apply, or empty
  /// A rig with neither a profile nor a commissioning: its LQR is unidentified_rig_lqr()'s.
  bool unidentified_rig = false;
  std::string http = "127.0.0.1:8080";  ///< ADDRESS:PORT of the API and dashboard, or "off"
  std::string token;                    ///< bearer token for mutating requests; empty = none
  std::string web_dir;  ///< the dashboard's files; empty = the installed or built ones
  /// The agent socket (docs/AGENTS.md): a path, "off", or empty for <state_dir>/agent.sock.
  std::string agent_socket;
  /// Why there is none although none was asked to be off (the default path too long), or empty.
  std::string agent_socket_unavailable;
  /// api.allowed_origins: pages (scheme://host[:port]) that may send mutating requests.
  std::vector<std::string> allowed_origins;
  /// api.allowed_hosts: names the API answers to besides loopback names and IP addresses.
  std::vector<std::string> allowed_hosts;
};

/// The longest path a Unix socket may bind (sun_path less its terminating NUL).
inline constexpr std::size_t kAgentSocketPathMax = 107;

/// The serve.* and agent.* keys.
const ParamTable<ServeParams>& serve_params();

/// Sets a declared key (serve.*, rig.* or the experiment's) from a JSON number, boolean or string;
/// returns the sentence naming what was wrong, or nothing.
std::optional<std::string> set_config_key(ServeConfig& config, const std::string& key,
                                          const nlohmann::json& value);

/// Keys that may change while the daemon runs (PATCH /config, SIGHUP's reload of the config
/// file); they take effect with the next session, or its end.
std::span<const std::string_view> runtime_keys();

/// What a reload of the configuration changes: the runtime keys whose value differs (set in
/// `running`), and the other keys that differ, which need a restart.
struct ConfigReload {
  std::vector<std::string> applied;  ///< "key=value"
  std::vector<std::string> need_restart;
};
ConfigReload apply_runtime_keys(const ServeConfig& fresh, ServeConfig& running);

struct ServeOptions {
  std::string config_file;
  std::optional<std::string> preset;
  std::optional<std::string> state_dir;
  std::optional<double> sim_speed;
  std::optional<std::string> http;
  std::optional<std::string> token_file;
  std::optional<std::string> web_dir;
  std::optional<std::string> plant;
  std::optional<std::string> serial;
  std::optional<std::string> plant_profile;  ///< a profile of plant.* and sensor.* keys
  std::vector<std::string> assignments;      ///< key=value, experiment or serve.* keys
};

/// The API's bearer token: $QBEAM_API_TOKEN, else the first line of `token_file` (trailing
/// blanks dropped), else empty. Throws UsageError when the file cannot be read or is empty.
std::string api_token(const std::string& token_file);

/// A plant profile (what qbeamd identify writes): a JSON object of plant.* and sensor.* keys with
/// numbers in their units, as key=value assignments. Throws UsageError naming the file and what
/// is wrong (not JSON, another key, not a number); the values' bounds are checked where applied.
std::vector<std::string> plant_profile_assignments(const std::string& path);

/// The same from a parsed profile; `where` names it in the errors.
std::vector<std::string> plant_profile_assignments(const nlohmann::json& profile,
                                                   const std::string& where);

/// What `qbeamd commission` leaves in the state directory for the rig's daemon: the preset it
/// learned with, its seed and the rig's identified profile.
struct Commissioned {
  std::string file;
  std::string preset;
  std::vector<std::string> profile;  ///< key=value
  /// The learning's run.seed: the gate's evaluation stream, so that the daemon's gate judges as
  /// the commissioning's did.
  std::optional<std::int64_t> seed;
  /// The controller the commissioning verified on the rig (tabular or network): what the daemon
  /// resumes with (serve.after_learning).
  std::optional<std::string> mode;
};
/// <state_dir>/commissioning/serve.json.
std::filesystem::path commissioned_file(const std::string& state_dir);
/// The commissioned rig of `state_dir`, nothing when it has none; UsageError naming the file when
/// it does not read.
std::optional<Commissioned> load_commissioned(const std::string& state_dir);

/// The config file (JSON object of "preset", "state_dir" and declared keys), then the plant
/// profile, then the command line over it. On the rig (plant firmata) with a commissioned state
/// directory, its preset (unless --preset or the file's "preset") and its profile (unless
/// --plant-profile) are used. Throws UsageError naming the first bad key or value.
ServeConfig build_serve_config(const ServeOptions& options);
/// The same from an already parsed config file (`options.config_file` is not read).
ServeConfig build_serve_config(const nlohmann::json& file, const ServeOptions& options);

/// "ADDRESS:PORT" ("[::1]:8080" for IPv6) → address and port; nothing when malformed.
std::optional<std::pair<std::string, int>> parse_listen_address(const std::string& text);

}  // namespace qbeam::daemon
