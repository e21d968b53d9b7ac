// `qbeamd serve`: the wiring. The plant, the loop and its handle, the supervisor and the API are
// made here, the process prepared for the real-time thread (memory locked, small stacks, PM QoS),
// the loop started on it, and every way out goes through level_and_stop().
#include "serve/serve.hpp"

#include <pthread.h>

#include <algorithm>
#include <csignal>
#include <cstring>
#include <filesystem>

#include "api_backend/backend.hpp"
#include "common/atomic_file.hpp"
#include "common/blocked_signals.hpp"
#include "common/clock.hpp"
#include "common/error.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "loop/loop_handle.hpp"
#include "qbeam/api/rest_server.hpp"
#include "rt/thread.hpp"
#include "serve/agent_server.hpp"
#include "serve/commission_handover.hpp"
#include "serve/plant_factory.hpp"
#include "serve/pm_qos.hpp"
#include "serve/shutdown.hpp"
#include "supervisor/sd_notifier.hpp"
#include "supervisor/supervisor.hpp"

#ifndef QBEAM_VERSION
#error "QBEAM_VERSION comes from CMake's PROJECT_VERSION"
#endif

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kServerThreadStack = std::size_t{512} * 1024;
constexpr std::size_t kLoopThreadStack = std::size_t{1024} * 1024;

/// Where the dashboard's files are: the configured directory, else the installed one, else the
/// build tree's (web/dist beside the build's daemon/qbeamd, found from the running binary so that
/// no build path is compiled in); empty when there is none.
std::string resolve_web_dir(const std::string& configured) {
  if (!configured.empty()) {
    return configured;
  }
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  const fs::path built = exe.is_absolute() ? exe.parent_path().parent_path() / "web" / "dist" : "";
  for (const fs::path& candidate : {fs::path(QBEAM_INSTALLED_WEB_DIR), built}) {
    if (!candidate.empty() && fs::is_regular_file(candidate / "index.html", ec)) {
      return candidate.string();
    }
  }
  return {};
}

/// The REST server on config.http, or nothing when it is off. Throws when it cannot listen.
std::unique_ptr<api::RestServer> start_api(const ServeConfig& config, api::Backend& backend) {
  if (config.http == "off") {
    return nullptr;
  }
  const auto [host, port] = *parse_listen_address(config.http);
  api::RestOptions options;
  options.address = host;
  options.port = port;
  options.token = config.token;
  options.web_dir = resolve_web_dir(config.web_dir);
  options.version = QBEAM_VERSION;
  options.max_streams = config.serve.http_streams;
  options.workers = config.serve.http_workers;
  options.max_connections = config.serve.http_connections;
  options.allowed_origins = config.allowed_origins;
  options.allowed_hosts = config.allowed_hosts;
  auto rest = std::make_unique<api::RestServer>(backend, options);
  rest->start();
  return rest;
}

/// The start's two lines: what is served where, and the API's address.
void log_serving(const ServeConfig& config, bool rig, bool realtime, int api_port) {
  const double period_s = config.experiment.learn.period_s;
  log(kLogInfo,
      "serving preset " + config.preset +
          (rig ? " on the rig at " + config.serial + ": period " + fixed(period_s, 4) + " s"
               : " on the simulated plant: period " + fixed(period_s, 4) + " s at sim speed " +
                     fixed(config.serve.sim_speed, 1)) +
          (realtime ? ", SCHED_FIFO" : ", SCHED_OTHER") + "; state in " + config.state_dir);
  if (config.unidentified_rig) {
    std::string keys;
    for (const auto& assignment : unidentified_rig_lqr()) {
      keys += (keys.empty() ? "" : ", ") + std::string(assignment);
    }
    log(kLogInfo,
        "the rig has no identified model: placement and the fallback use the LQR for "
        "any rig (" +
            keys + "); qbeamd commission designs them from the rig's own");
  }
  if (!config.commissioned.empty()) {
    log(kLogInfo, "the commissioned rig's preset and plant model (" + config.commissioned +
                      "): the gate, the fallback and placement use it");
  }
  if (api_port >= 0) {
    const auto [host, port] = *parse_listen_address(config.http);
    const bool v6 = host.find(':') != std::string::npos;
    log(kLogInfo, "API and dashboard on http://" + (v6 ? "[" + host + "]" : host) + ":" +
                      std::to_string(api_port) + "/" +
                      (config.token.empty() ? "" : " (mutating requests need the token)"));
  }
}

/// A test write into the state directory: empty when it took it, else the error. A state
/// directory that cannot be written is a decision, not a log line: with serve.state_required
/// this throws UsageError naming it; otherwise it warns.
std::string probe_state_dir(const ServeConfig& config) {
  const fs::path state_dir = config.state_dir;
  try {
    const fs::path probe = state_dir / ".qbeam-write-test";
    write_file_atomically(probe, "qbeam\n");
    fs::remove(probe);
    return {};
  } catch (const std::exception& e) {
    std::string error = e.what();
    if (config.serve.state_required) {
      throw UsageError{"state directory " + state_dir.string() + " cannot be written (" + error +
                       ") and serve.state_required is on"};
    }
    log(kLogWarning, "state directory " + state_dir.string() + " cannot be written (" + error +
                         "): nothing learned will be saved; learning sessions are refused "
                         "unless a request says \"save\": false");
    return error;
  }
}

/// How a serve starts: as asked, or again after a commissioning held the rig.
enum class Start : std::uint8_t {
  kAsConfigured,  ///< serve.start_mode
  kCommissioned,  ///< with what the commissioning verified (the gate tests it first)
  kHandedBack,    ///< idle: a commissioning that failed or was stopped levelled the beam
};

/// serve.start_mode, unless it is learn and the state directory held what was learned: then
/// (serve.resume) the daemon balances with it, as after a session, and says so. A rig that lost
/// power comes back holding the ball, not relearning from the first trial. After a
/// commissioning: what it verified, or idle when it did not commission the rig.
Mode start_mode(const ServeConfig& config, bool learned, Supervisor& supervisor, Start start) {
  if (start == Start::kHandedBack) {
    return Mode::kIdle;
  }
  if (start == Start::kCommissioned && learned) {
    const Mode resumed = supervisor.resume_mode();
    log(kLogInfo, "commissioned: entering " + std::string(mode_name(resumed)) +
                      " with the verified Q and network");
    return resumed;
  }
  const Mode mode = config.serve.start_mode;
  if (mode != Mode::kLearn || !learned || !config.serve.resume) {
    return mode;
  }
  // As at a session's end: the gate tests what was saved before it drives.
  const Mode resumed = supervisor.resume_mode();
  log(kLogInfo, "resuming with the Q and network of " + config.state_dir + ": entering " +
                    std::string(mode_name(resumed)) +
                    " (POST /api/v1/trials learns again; serve.resume=false relearns at every "
                    "start)");
  return resumed;
}

/// SIGHUP (systemctl reload): the config file and command line read again; the runtime keys
/// take effect, the others are named as needing a restart. A file that no longer parses changes
/// nothing. There are no log files to reopen: the log is stderr (the journal under systemd).
void reload_config(const ServeOptions& options, Supervisor& supervisor) {
  SdNotifier::reloading();
  try {
    const ServeConfig fresh = build_serve_config(options);
    ConfigReload reload;
    supervisor.config().update(
        [&](ServeConfig& running) { reload = apply_runtime_keys(fresh, running); });
    std::string line =
        "SIGHUP: reloaded " +
        (options.config_file.empty() ? std::string("the command line") : options.config_file) +
        ": ";
    line += reload.applied.empty() ? std::string("no runtime key changed") : "";
    for (std::size_t i = 0; i < reload.applied.size(); ++i) {
      line += (i == 0 ? "" : ", ") + reload.applied[i];
    }
    if (!reload.need_restart.empty()) {
      line += "; changed but fixed while running (restart to apply):";
      for (const auto& key : reload.need_restart) {
        line += " " + key;
      }
    }
    log(reload.need_restart.empty() ? kLogInfo : kLogWarning, line);
  } catch (const std::exception& e) {
    log(kLogWarning, std::string("SIGHUP: ") + e.what() + "; the running configuration stays");
  }
  SdNotifier::ready();
}

/// The last line: how it stopped, and the loop's figures.
void log_stopped(LoopHandle& handle, int exit_signal) {
  const LoopStatus status = handle.status();
  const LoopLatency latency = handle.latency();
  log(kLogInfo, std::string("stopped") +
                    (exit_signal != 0 ? std::string(" on ") + strsignal(exit_signal) : "") +
                    " after " + std::to_string(status.periods) + " periods, " +
                    std::to_string(status.overruns) + " overruns; wake-up latency p99 " +
                    fixed(latency.wakeup.quantile_us(0.99), 0) + " us, max " +
                    std::to_string(latency.wakeup.max_ns / 1000) + " us");
}

/// What one serve ended with: the exit code, or another serve to run (after a commissioning).
struct Served {
  int exit_code = 0;
  std::optional<Start> again;
};

/// The loop stopped for a commissioning: the beam levelled, what the rings held taken, Q and the
/// network saved, the port closed; then `qbeamd commission` runs on it (the API stays up) and
/// serve starts again on what it left in the state directory, unless a signal ended it.
Served hand_over(const sigset_t& signals, const ServeOptions& options, const ServeConfig& config,
                 Supervisor& supervisor, LoopHandle& handle, rt::FifoThread& rt, FirmataPlant* rig,
                 double wall_period_s) {
  SdNotifier::reloading();
  log(kLogInfo, "commissioning: the beam levelled and the rig handed over to qbeamd commission");
  supervisor.commissioning().released();  // from here on writes are refused, the plant not ready
  level_and_stop(handle, rt, rig, wall_period_s);
  try {
    supervisor.tick(monotonic_ns(), wall_period_s);
  } catch (const std::exception& e) {
    log(kLogErr, std::string("housekeeping at the handover: ") + e.what());
  }
  supervisor.persist_all();
  if (rig != nullptr) {
    rig->release();
  }
  const std::optional<CommissionRequest> request = supervisor.commissioning().take_request();
  const int exit_signal = run_commissioning(signals, supervisor,
                                            request.value_or(CommissionRequest{}), options, config);
  if (exit_signal != 0) {
    log(kLogInfo, std::string("stopped on ") + strsignal(exit_signal) + " while commissioning");
    return {};
  }
  const bool commissioned = supervisor.commissioning().state() == CommissioningState::kCompleted;
  log(kLogInfo, commissioned ? "serving again on the commissioned rig"
                             : "serving again, idle: the rig was not commissioned");
  return {0, commissioned ? Start::kCommissioned : Start::kHandedBack};
}

/// The agent socket's server, or nothing when it is off or cannot bind (said in the log).
std::unique_ptr<AgentServer> start_agent_server(const ServeConfig& config, LoopHandle& loop) {
  if (config.agent_socket == "off") {
    if (!config.agent_socket_unavailable.empty()) {
      log(kLogWarning, config.agent_socket_unavailable);
    }
    return nullptr;
  }
  try {
    auto server = std::make_unique<AgentServer>(
        loop,
        AgentServer::Settings{config.agent_socket, config.token, config.serve.agent_deadline_misses,
                              config.serve.agent_fallback});
    log(kLogInfo, "agent socket on " + config.agent_socket);
    return server;
  } catch (const std::exception& e) {
    log(kLogWarning, std::string(e.what()) + "; no agent can connect");
    return nullptr;
  }
}

/// One serve, its SIGTERM, SIGINT and SIGHUP taken from `signals` (blocked in every thread).
Served serve_once(const ServeOptions& options, Start start, const sigset_t& signals) {
  ServeConfig config = build_serve_config(options);
  const fs::path state_dir = config.state_dir;
  std::error_code ec;
  fs::create_directories(state_dir, ec);
  if (ec) {
    throw UsageError{"state directory " + state_dir.string() + ": " + ec.message()};
  }
  const std::string unwritable = probe_state_dir(config);
  // A client that hangs up mid-response must not end the daemon.
  std::signal(SIGPIPE, SIG_IGN);

  const ExperimentConfig& experiment = config.experiment;
  MadePlant made = make_plant(config, state_dir);
  FirmataPlant* rig = made.rig;
  ControlLoop loop(experiment, std::move(made.plant));
  LoopHandle handle(loop);
  Supervisor supervisor(handle, config);
  if (!unwritable.empty()) {
    supervisor.store().set_unwritable(unwritable);
  }
  supervisor.calibration().set(made.calibration, made.saved_calibration);
  const bool learned = supervisor.load_saved_state();
  ApiBackend backend(supervisor);

  // Threads made from here on (the API's pool) get small stacks: mlockall below would otherwise
  // lock glibc's default 8 MiB for each.
  rt::set_default_stack_size(kServerThreadStack);
  // Everything mapped now (the loop, its rings and tables) is populated and locked; what is mapped
  // later (server threads' stacks, their malloc arenas) is locked page by page as it is touched.
  std::string lock_error = "off (serve.lock_memory=false)";
  if (config.serve.lock_memory) {
    lock_error = rt::lock_memory();
    if (const std::string& error = lock_error; !error.empty()) {
      log(kLogWarning, "mlockall failed (" + error + "); the loop may page-fault");
    }
  }
  const double wall_period_s = experiment.learn.period_s / config.serve.sim_speed;
  // With the loop pinned, every other thread (this one, the rig's link, the API's pool, the
  // refiner) is started off its CPU.
  if (const std::string error = rt::keep_off_cpu(config.serve.cpu); !error.empty()) {
    log(kLogWarning, "the other threads share the control thread's CPU: " + error);
  }
  if (rig != nullptr) {
    // The link thread: after mlockall, with a small stack; just below the loop's priority.
    rig->start(link_priority(config.serve));
  }
  const PmQosRequest pm_qos(config.serve.cpu_dma_latency_us);  // held until the daemon exits
  ServeFacts& facts = supervisor.facts();
  facts.memory_locked = lock_error.empty();
  facts.memory_lock_error = lock_error;
  facts.pm_qos_held = pm_qos.held();
  facts.pm_qos_latency_us = pm_qos.latency_us();
  facts.pm_qos_error = pm_qos.error();
  rt::FifoThread rt(
      {"qbeam-loop", "control", config.serve.rt_priority, config.serve.cpu, kLoopThreadStack},
      [&loop, wall_period_s] { loop.run(wall_period_s); });
  facts.realtime = rt.realtime();
  if (!rt.warning().empty()) {
    log(kLogWarning, rt.warning());
  }
  std::unique_ptr<api::RestServer> rest;
  try {
    rest = start_api(config, backend);
  } catch (const std::exception& e) {
    log(kLogErr, std::string("API: ") + e.what());
    level_and_stop(handle, rt, rig, wall_period_s);
    supervisor.persist_all();
    return {1, std::nullopt};
  }

  log_serving(config, rig != nullptr, rt.realtime(), rest ? rest->port() : -1);

  // The agent socket (docs/AGENTS.md): after the API, on its own thread.
  std::unique_ptr<AgentServer> agent_server = start_agent_server(config, handle);

  // The rig: once its link is up.
  supervisor.housekeeping().start_when_ready(start_mode(config, learned, supervisor, start));

  int exit_signal = 0;
  int exit_code = 0;
  try {
    exit_signal =
        housekeep_until_signal(signals, supervisor, config.serve.duration_s, wall_period_s,
                               [&] { reload_config(options, supervisor); });
  } catch (const std::exception& e) {
    log(kLogErr, std::string("housekeeping failed: ") + e.what() + "; shutting down");
    exit_code = 1;
  }
  agent_server.reset();  // the fallback takes the ball before anything else stops
  if (exit_signal == kCommissionAsked) {
    Served served = hand_over(signals, options, config, supervisor, handle, rt, rig, wall_period_s);
    supervisor.shut_down();
    if (rest) {
      rest->stop();
    }
    return served;
  }

  // Shutdown: level the beam first (the API's threads may take a moment to close), then close
  // the API, stop the loop, persist what was learned.
  SdNotifier::stopping();
  supervisor.shut_down();
  level_and_stop(handle, rt, rig, wall_period_s);
  if (rest) {
    rest->stop();
  }
  try {
    supervisor.tick(monotonic_ns(), wall_period_s);  // what the last periods left in the rings
  } catch (const std::exception& e) {
    log(kLogErr, std::string("housekeeping at shutdown: ") + e.what());
  }
  supervisor.persist_all();
  log_stopped(handle, exit_signal);
  return {exit_code, std::nullopt};
}

}  // namespace

int run_serve_command(const ServeOptions& options) {
  // SIGTERM, SIGINT and SIGHUP are taken by sigtimedwait in each serve, blocked from here to the
  // exit (one between two serves waits for the next, one during shutdown changes nothing);
  // every thread inherits the mask.
  const BlockedSignals blocked({SIGTERM, SIGINT, SIGHUP}, false);
  Start start = Start::kAsConfigured;
  for (;;) {
    const Served served = serve_once(options, start, blocked.set());
    if (!served.again) {
      return served.exit_code;
    }
    start = *served.again;
  }
}

}  // namespace qbeam::daemon
