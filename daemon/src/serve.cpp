#include "serve.hpp"

#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#include <array>
#include <charconv>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <ctime>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "cli.hpp"
#include "experiment_report.hpp"
#include "log.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/api/request_guard.hpp"
#include "qbeam/api/rest_server.hpp"
#include "qbeam/core/experiment.hpp"
#include "supervisor.hpp"
#include "text_format.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

#define QBEAM_BIND_SERVE(...) QBEAM_PARAM_BIND(ServeParams, , "serve.", __VA_ARGS__)
const std::vector<ParamBinding<ServeParams>> kServeBindings{QBEAM_SERVE_PARAMS(QBEAM_BIND_SERVE)};
const ParamTable<ServeParams> kServeTable{kServeBindings};

/// Sets `key` from text through whichever table declares it (serve.* or the experiment's).
std::optional<std::string> set_key(ServeConfig& config, const std::string& key,
                                   const std::string& text) {
  if (kServeTable.find(key) != nullptr) {
    return kServeTable.set(config.serve, key, text);
  }
  if (rig_params().find(key) != nullptr) {
    return rig_params().set(config.rig, key, text);
  }
  return experiment_params().set(config.experiment, key, text);
}

void set_from_json(ServeConfig& config, const std::string& key, const json& value) {
  if (auto error = set_config_key(config, key, value)) {
    throw UsageError{"config: " + *error};
  }
}

/// api.allowed_origins / api.allowed_hosts, or nullptr for any other key.
std::vector<std::string>* list_key(ServeConfig& config, const std::string& key) {
  if (key == "api.allowed_origins") {
    return &config.allowed_origins;
  }
  if (key == "api.allowed_hosts") {
    return &config.allowed_hosts;
  }
  return nullptr;
}

/// A list key from --set (or a string in the config file): comma-separated.
void set_list_text(std::vector<std::string>& list, const std::string& text) {
  list.clear();
  std::stringstream items(text);
  std::string item;
  while (std::getline(items, item, ',')) {
    if (!item.empty()) {
      list.push_back(item);
    }
  }
}

/// A list key from the config file: an array of strings (or one comma-separated string).
void set_list(std::vector<std::string>& list, const std::string& key, const json& value) {
  if (value.is_string()) {
    set_list_text(list, value.get<std::string>());
    return;
  }
  list.clear();
  if (!value.is_array()) {
    throw UsageError{"config: " + key + ": expected an array of strings"};
  }
  for (const auto& item : value) {
    if (!item.is_string()) {
      throw UsageError{"config: " + key + ": expected an array of strings"};
    }
    list.push_back(item.get<std::string>());
  }
}

void set_from_text(ServeConfig& config, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw UsageError{"--set '" + assignment + "' is not of the form key=value"};
  }
  const std::string key = assignment.substr(0, eq);
  const std::string value = assignment.substr(eq + 1);
  if (auto* list = list_key(config, key)) {
    set_list_text(*list, value);
    return;
  }
  if (auto error = set_key(config, key, value)) {
    throw UsageError{"--set " + *error};
  }
}

std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

#if defined(__SANITIZE_THREAD__)
// ThreadSanitizer's per-thread state is 786 KiB of static TLS, which glibc carves out of each
// thread's stack: without this a 512 KiB stack cannot be created (EINVAL) and the loop's 1 MiB
// one overflows while it prefaults.
constexpr std::size_t kStackTls = std::size_t{1024} * 1024;
#else
constexpr std::size_t kStackTls = 0;
#endif
constexpr std::size_t kServerThreadStack = std::size_t{512} * 1024 + kStackTls;
constexpr std::size_t kLoopThreadStack = std::size_t{1024} * 1024 + kStackTls;

struct RtThread {
  pthread_t thread{};
  bool realtime = false;
  std::string warning;
};

void* rt_main(void* arg) {
  // Prefault the stack the loop will use, so its first periods do not page-fault.
  constexpr std::size_t kPrefault = std::size_t{256} * 1024;
  std::array<char, kPrefault> stack;
  std::memset(stack.data(), 0, stack.size());
  asm volatile("" : : "r"(stack.data()) : "memory");  // keep the writes
  auto* job = static_cast<std::pair<ControlLoop*, double>*>(arg);
  job->first->run(job->second);
  return nullptr;
}

/// Starts the loop on a SCHED_FIFO thread, or on a normal one (with a warning) without the
/// privilege for it.
RtThread start_rt_thread(std::pair<ControlLoop*, double>& job, const ServeParams& params) {
  RtThread out;
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstacksize(&attr, kLoopThreadStack);
  pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
  pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
  sched_param sp{};
  sp.sched_priority = params.rt_priority;
  pthread_attr_setschedparam(&attr, &sp);
  if (params.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<std::size_t>(params.cpu), &set);
    pthread_attr_setaffinity_np(&attr, sizeof set, &set);
  }
  int rc = pthread_create(&out.thread, &attr, rt_main, &job);
  if (rc == 0) {
    out.realtime = true;
  } else {
    out.warning = std::string("no SCHED_FIFO for the control thread (") + std::strerror(rc) +
                  "); running it on SCHED_OTHER";
    pthread_attr_setinheritsched(&attr, PTHREAD_INHERIT_SCHED);
    rc = pthread_create(&out.thread, &attr, rt_main, &job);
    if (rc != 0) {
      pthread_attr_destroy(&attr);
      throw std::runtime_error(std::string("cannot start the control thread: ") +
                               std::strerror(rc));
    }
  }
  pthread_attr_destroy(&attr);
  return out;
}

}  // namespace

void log(int priority, const std::string& line) {
  static const bool journal = std::getenv("JOURNAL_STREAM") != nullptr;
  if (journal) {
    std::cerr << "<" << priority << ">" << line << "\n";
  } else {
    std::cerr << "qbeamd: " << line << "\n";
  }
}

const ParamTable<ServeParams>& serve_params() { return kServeTable; }

std::optional<std::string> set_config_key(ServeConfig& config, const std::string& key,
                                          const json& value) {
  std::string text;
  if (value.is_string()) {
    text = value.get<std::string>();
  } else if (value.is_boolean()) {
    text = value.get<bool>() ? "true" : "false";
  } else if (value.is_number()) {
    std::ostringstream out;
    out.precision(17);
    out << value.get<double>();
    text = out.str();
  } else {
    return key + ": expected a number, boolean or string";
  }
  return set_key(config, key, text);
}

ServeConfig build_serve_config(const ServeOptions& options) {
  json file = json::object();
  if (!options.config_file.empty()) {
    std::ifstream in(options.config_file);
    if (!in) {
      throw UsageError{"--config: cannot open '" + options.config_file + "'"};
    }
    try {
      file = json::parse(in);
    } catch (const json::parse_error& e) {
      throw UsageError{"--config: " + options.config_file + " is not JSON: " + e.what()};
    }
    if (!file.is_object()) {
      throw UsageError{"--config: " + options.config_file + " must hold a JSON object"};
    }
  }
  return build_serve_config(file, options);
}

ServeConfig build_serve_config(const json& file, const ServeOptions& options) {
  if (!file.is_object()) {
    throw UsageError{"config: must be a JSON object"};
  }
  if (file.contains("preset") && !file.at("preset").is_string()) {
    throw UsageError{"config: preset: expected a string"};
  }
  ServeConfig config;
  std::string token_file;
  const auto named = file.find("preset");
  std::string preset =
      options.preset.value_or(named != file.end() ? named->get<std::string>() : "paper");
  if (auto error = apply_preset(config.experiment, preset)) {
    throw UsageError{"preset: " + *error};
  }
  config.preset = preset;
  for (const auto& [key, value] : file.items()) {
    if (key == "preset") {
      continue;
    }
    if (key == "state_dir" || key == "http" || key == "api_token_file" || key == "web_dir" ||
        key == "plant" || key == "serial") {
      if (!value.is_string()) {
        throw UsageError{"config: " + key + ": expected a string"};
      }
      const std::string text = value.get<std::string>();
      (key == "state_dir" ? config.state_dir
       : key == "http"    ? config.http
       : key == "web_dir" ? config.web_dir
       : key == "plant"   ? config.plant
       : key == "serial"  ? config.serial
                          : token_file) = text;
      continue;
    }
    if (auto* list = list_key(config, key)) {
      set_list(*list, key, value);
      continue;
    }
    if (kServeTable.find(key) == nullptr && rig_params().find(key) == nullptr &&
        experiment_params().find(key) == nullptr) {
      throw UsageError{"config: unknown key '" + key + "'"};
    }
    set_from_json(config, key, value);
  }
  for (const auto& assignment : options.assignments) {
    set_from_text(config, assignment);
  }
  if (options.sim_speed) {
    set_from_text(config, "serve.sim_speed=" + std::to_string(*options.sim_speed));
  }
  if (options.state_dir) {
    config.state_dir = *options.state_dir;
  }
  if (config.state_dir.empty()) {
    const char* env = std::getenv("STATE_DIRECTORY");
    config.state_dir = env != nullptr ? std::string(env) : std::string("state");
  }
  if (auto error = validate(config.experiment)) {
    throw UsageError{*error};
  }
  config.plant = options.plant.value_or(config.plant);
  config.serial = options.serial.value_or(config.serial);
  if (config.plant != "sim" && config.plant != "firmata") {
    throw UsageError{"plant: '" + config.plant + "' is not sim or firmata"};
  }
  if (config.plant == "firmata" && config.serial.empty()) {
    throw UsageError{"plant firmata needs the rig's port: --serial /dev/ttyACM0 (or \"serial\")"};
  }
  if (config.plant == "firmata" && config.serve.sim_speed != 1.0) {
    throw UsageError{
        "serve.sim_speed: the rig runs in real time; only the simulated plant runs at " +
        fixed(config.serve.sim_speed, 1) + "x"};
  }
  if (config.rig.reconnect_max_s < config.rig.reconnect_min_s) {
    throw UsageError{"rig.reconnect_max_s must not be below rig.reconnect_min_s"};
  }
  config.http = options.http.value_or(config.http);
  config.web_dir = options.web_dir.value_or(config.web_dir);
  token_file = options.token_file.value_or(token_file);
  if (config.http != "off" && !parse_listen_address(config.http)) {
    throw UsageError{"http: '" + config.http +
                     "' is not ADDRESS:PORT (e.g. 127.0.0.1:8080) or off"};
  }
  try {
    (void)api::RequestGuard(config.allowed_origins, config.allowed_hosts);
  } catch (const std::invalid_argument& e) {
    throw UsageError{std::string("config: ") + e.what()};
  }
  if (const char* env = std::getenv("QBEAM_API_TOKEN"); env != nullptr && *env != '\0') {
    config.token = env;
  } else if (!token_file.empty()) {
    std::ifstream in(token_file);
    if (!in) {
      throw UsageError{"api token file: cannot open '" + token_file + "'"};
    }
    std::getline(in, config.token);
    while (!config.token.empty() &&
           std::isspace(static_cast<unsigned char>(config.token.back())) != 0) {
      config.token.pop_back();
    }
    if (config.token.empty()) {
      throw UsageError{"api token file: '" + token_file + "' holds no token"};
    }
  }
  return config;
}

std::optional<std::pair<std::string, int>> parse_listen_address(const std::string& text) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == text.size()) {
    return std::nullopt;
  }
  std::string host = text.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  int port = 0;
  const std::string digits = text.substr(colon + 1);
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), port);
  if (ec != std::errc{} || end != digits.data() + digits.size() || port < 0 || port > 65535) {
    return std::nullopt;
  }
  return std::make_pair(host, port);
}

/// Where the dashboard's files are: the configured directory, else the installed one, else the
/// source tree's build output; empty when there is none.
std::string resolve_web_dir(const std::string& configured) {
  if (!configured.empty()) {
    return configured;
  }
  for (const char* candidate : {QBEAM_INSTALLED_WEB_DIR, QBEAM_SOURCE_WEB_DIR}) {
    if (fs::is_regular_file(fs::path(candidate) / "index.html")) {
      return candidate;
    }
  }
  return {};
}

namespace {

/// The REST server on config.http, or nothing when it is off. Throws when it cannot listen.
std::unique_ptr<api::RestServer> start_api(const ServeConfig& config, Supervisor& supervisor) {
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
  auto rest = std::make_unique<api::RestServer>(supervisor, options);
  rest->start();
  return rest;
}

/// The plant the configuration names, with the saved calibration (or the default).
struct MadePlant {
  std::unique_ptr<Plant> plant;
  FirmataPlant* rig = nullptr;  ///< the plant, when it is the rig
  Calibration calibration;
  bool saved_calibration = false;
};

/// The plant the configuration names. A saved calibration whose servo cannot reach the
/// configured angle limit lowers it (and the action range with it) in `config`.
MadePlant make_plant(ServeConfig& config, const fs::path& state_dir) {
  ExperimentConfig& experiment = config.experiment;
  const double length_m = experiment.plant.beam_length_m;
  MadePlant out;
  std::optional<Calibration> saved;
  try {
    saved = load_calibration(state_dir / "calibration.json", length_m,
                             experiment.plant.angle_limit_rad);
  } catch (const std::exception& e) {
    if (config.plant == "firmata") {
      throw UsageError{std::string("calibration: ") +
                       e.what()};  // a wrong map moves the beam wrong
    }
    log(kLogWarning, std::string("calibration ignored on the simulated plant: ") + e.what());
  }
  out.saved_calibration = saved.has_value();
  out.calibration = saved.value_or(default_calibration(length_m));
  if (config.plant == "firmata") {
    const double limit_rad =
        effective_angle_limit_rad(out.calibration, experiment.plant.angle_limit_rad);
    if (limit_rad < experiment.plant.angle_limit_rad) {
      log(kLogWarning, "calibration: the servo reaches ±" +
                           fixed(out.calibration.beam_limit_deg, 1) +
                           " deg of beam tilt; the angle limit (and the learned actions' range) "
                           "is that, not plant.angle_limit_deg " +
                           fixed(experiment.plant.angle_limit_rad / kRadPerDeg, 1));
      experiment.plant.angle_limit_rad = limit_rad;
      experiment.learn.action_limit_rad = std::min(experiment.learn.action_limit_rad, limit_rad);
    }
    if (!saved) {
      log(kLogWarning, "no calibration.json in " + state_dir.string() +
                           ": using 0-1023 over the beam and servo level at 90 degrees; run "
                           "qbeamd calibrate first");
    }
    auto firmata =
        std::make_unique<FirmataPlant>(config.serial, config.rig, experiment, out.calibration);
    out.rig = firmata.get();
    out.plant = std::move(firmata);
  } else {
    auto sim = std::make_unique<SimPlant>(
        experiment, derive_seed(static_cast<std::uint64_t>(experiment.run.seed), 3));
    sim->stall_once(config.serve.sim_stall_after_s, config.serve.sim_stall_s);
    sim->set_sim_speed(config.serve.sim_speed);
    out.plant = std::move(sim);
  }
  return out;
}

/// Every 10 ms: drain the loop's rings, follow the session, feed the watchdog; until SIGTERM or
/// SIGINT (returned) or `duration_s` (0 returned).
int housekeep(const sigset_t& signals, Supervisor& supervisor, double duration_s,
              double wall_period_s) {
  const std::int64_t started = monotonic_ns();
  const auto duration_ns = static_cast<std::int64_t>(duration_s * 1e9);
  while (true) {
    timespec tick{0, 10'000'000};
    const int sig = sigtimedwait(&signals, nullptr, &tick);
    if (sig == SIGTERM || sig == SIGINT) {
      return sig;
    }
    const std::int64_t now = monotonic_ns();
    if (duration_ns > 0 && now - started >= duration_ns) {
      return 0;
    }
    supervisor.tick(now, wall_period_s);
  }
}

/// A PM QoS request on /dev/cpu_dma_latency: the kernel keeps every CPU out of idle states
/// whose exit takes longer than the bound while the descriptor stays open (cyclictest does the
/// same; without it each wake-up of the loop pays the exit from a deep idle state).
class PmQosRequest {
 public:
  explicit PmQosRequest(int latency_us) {
    if (latency_us < 0) {
      error_ = "off (serve.cpu_dma_latency_us = -1)";
      return;
    }
    fd_ = ::open("/dev/cpu_dma_latency", O_RDWR | O_CLOEXEC);
    const auto value = static_cast<std::int32_t>(latency_us);
    if (fd_ < 0 || ::write(fd_, &value, sizeof value) != static_cast<ssize_t>(sizeof value)) {
      error_ = std::string("/dev/cpu_dma_latency: ") + std::strerror(errno);
      if (fd_ >= 0) {
        ::close(fd_);
        fd_ = -1;
      }
      log(kLogWarning, "PM QoS not held (" + error_ +
                           "): idle CPUs may take deep idle states and every wake-up of the "
                           "loop pays their exit latency");
      return;
    }
    latency_us_ = latency_us;
  }
  PmQosRequest(const PmQosRequest&) = delete;
  PmQosRequest& operator=(const PmQosRequest&) = delete;
  PmQosRequest(PmQosRequest&&) = delete;
  PmQosRequest& operator=(PmQosRequest&&) = delete;
  ~PmQosRequest() {
    if (fd_ >= 0) {
      ::close(fd_);  // the request ends with the descriptor
    }
  }
  [[nodiscard]] bool held() const { return fd_ >= 0; }
  [[nodiscard]] int latency_us() const { return latency_us_; }
  [[nodiscard]] const std::string& error() const { return error_; }

 private:
  int fd_ = -1;
  int latency_us_ = -1;
  std::string error_;
};

/// The start's two lines: what is served where, and the API's address.
void log_serving(const ServeConfig& config, bool rig, bool realtime, int api_port) {
  const double period_s = config.experiment.learn.period_s;
  log(kLogInfo,
      "serving preset " + config.preset +
          (rig ? " on the rig at " + config.serial + ": period " + fixed(period_s, 4) + " s"
               : " on the simulated plant: period " + fixed(period_s, 4) + " s at sim speed " +
                     fixed(config.serve.sim_speed, 1)) +
          (realtime ? ", SCHED_FIFO" : ", SCHED_OTHER") + "; state in " + config.state_dir);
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

/// Every exit path ends here: command level, wait until the plant has taken it (the rig: the
/// servo message written to the port), bounded by 2 periods + 0.5 s; then stop the loop and, on
/// the rig, wait for the port's output to drain. Logs when the beam could not be levelled.
void level_and_stop(ControlLoop& loop, pthread_t thread, FirmataPlant* rig, double wall_period_s) {
  Command level;
  level.kind = Command::Kind::kSetMode;
  level.mode = Mode::kIdle;  // refused in safe, which holds the beam level already
  const std::uint64_t ticket = loop.post(level);
  const auto bound = std::chrono::duration<double>(2 * wall_period_s + 0.5);
  const auto deadline = std::chrono::steady_clock::now() + bound;
  bool levelled = false;
  while (!levelled && std::chrono::steady_clock::now() < deadline) {
    const LoopStatus st = loop.status();
    levelled = (ticket == 0 || st.applied_ticket >= ticket) && st.angle_rad == 0.0 &&
               (st.mode == Mode::kIdle || st.mode == Mode::kSafe) && st.angle_delivered;
    if (!levelled) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  loop.request_stop();
  pthread_join(thread, nullptr);
  if (rig != nullptr && levelled) {
    levelled = rig->drain_output(0.5);
  }
  if (!levelled) {
    log(kLogWarning, std::string("shutdown: the beam could not be levelled within ") +
                         fixed(bound.count(), 2) + " s" +
                         (rig != nullptr && !rig->link_up() ? " (the rig's link is down)" : ""));
  }
}

}  // namespace

int run_serve_command(const ServeOptions& options) {
  ServeConfig config = build_serve_config(options);
  const fs::path state_dir = config.state_dir;
  std::error_code ec;
  fs::create_directories(state_dir, ec);
  if (ec) {
    throw UsageError{"state directory " + state_dir.string() + ": " + ec.message()};
  }
  const std::string unwritable = probe_state_dir(config);
  // SIGTERM and SIGINT are taken by sigtimedwait below; every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  // A client that hangs up mid-response must not end the daemon.
  std::signal(SIGPIPE, SIG_IGN);

  const ExperimentConfig& experiment = config.experiment;
  MadePlant made = make_plant(config, state_dir);
  std::unique_ptr<Plant> plant = std::move(made.plant);
  FirmataPlant* rig = made.rig;
  const Calibration& calibration = made.calibration;
  const bool saved_calibration = made.saved_calibration;
  ControlLoop loop(experiment, std::move(plant));
  Supervisor supervisor(loop, config);
  if (!unwritable.empty()) {
    supervisor.set_state_unwritable(unwritable);
  }
  supervisor.set_calibration_state(calibration, saved_calibration);
  supervisor.load_saved_state();

  // Threads made from here on (the API's pool) get small stacks: mlockall below would otherwise
  // lock glibc's default 8 MiB for each.
  pthread_attr_t defaults;
  pthread_attr_init(&defaults);
  pthread_attr_setstacksize(&defaults, kServerThreadStack);
  pthread_setattr_default_np(&defaults);
  pthread_attr_destroy(&defaults);

  // Everything mapped now (the loop, its rings and tables) is populated and locked; what is mapped
  // later (server threads' stacks, their malloc arenas) is locked page by page as it is touched.
  // Locking future mappings whole (MCL_FUTURE without MCL_ONFAULT) populates each new thread's
  // stack inside pthread_create: a burst of new connections then cost the loop whole periods.
  if (config.serve.lock_memory &&
      (mlockall(MCL_CURRENT) != 0 || mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) != 0)) {
    log(kLogWarning,
        std::string("mlockall failed (") + std::strerror(errno) + "); the loop may page-fault");
  }
  const double wall_period_s = experiment.learn.period_s / config.serve.sim_speed;
  if (rig != nullptr) {
    rig->start();  // the link thread: after mlockall, with a small stack
  }
  const PmQosRequest pm_qos(config.serve.cpu_dma_latency_us);  // held until the daemon exits
  supervisor.set_pm_qos(pm_qos.held(), pm_qos.latency_us(), pm_qos.error());
  std::pair<ControlLoop*, double> job{&loop, wall_period_s};
  const RtThread rt = start_rt_thread(job, config.serve);
  supervisor.set_realtime(rt.realtime);
  if (!rt.warning.empty()) {
    log(kLogWarning, rt.warning);
  }
  std::unique_ptr<api::RestServer> rest;
  try {
    rest = start_api(config, supervisor);
  } catch (const std::exception& e) {
    log(kLogErr, std::string("API: ") + e.what());
    level_and_stop(loop, rt.thread, rig, wall_period_s);
    supervisor.persist_all();
    return 1;
  }

  log_serving(config, rig != nullptr, rt.realtime, rest ? rest->port() : -1);

  supervisor.start_when_ready(config.serve.start_mode);  // the rig: once its link is up

  int exit_signal = 0;
  int exit_code = 0;
  try {
    exit_signal = housekeep(signals, supervisor, config.serve.duration_s, wall_period_s);
  } catch (const std::exception& e) {
    log(kLogErr, std::string("housekeeping failed: ") + e.what() + "; shutting down");
    exit_code = 1;
  }

  // Shutdown: level the beam first (the API's threads may take a moment to close), then close
  // the API, stop the loop, persist what was learned.
  sd_notify(0, "STOPPING=1");
  supervisor.shut_down();
  level_and_stop(loop, rt.thread, rig, wall_period_s);
  if (rest) {
    rest->stop();
  }
  try {
    supervisor.tick(monotonic_ns(), wall_period_s);  // what the last periods left in the rings
  } catch (const std::exception& e) {
    log(kLogErr, std::string("housekeeping at shutdown: ") + e.what());
  }
  supervisor.persist_all();
  const LoopStatus status = loop.status();
  const LoopLatency latency = loop.latency();
  log(kLogInfo, std::string("stopped") +
                    (exit_signal != 0 ? std::string(" on ") + strsignal(exit_signal) : "") +
                    " after " + std::to_string(status.periods) + " periods, " +
                    std::to_string(status.overruns) + " overruns; wake-up latency p99 " +
                    fixed(latency.wakeup.quantile_us(0.99), 0) + " us, max " +
                    std::to_string(latency.wakeup.max_ns / 1000) + " us");
  return exit_code;
}

}  // namespace qbeam::daemon
