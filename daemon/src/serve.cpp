#include "serve.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <systemd/sd-daemon.h>

#include <array>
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
#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/experiment.hpp"
#include "text_format.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

#define QBEAM_BIND_SERVE(...) QBEAM_PARAM_BIND(ServeParams, , "serve.", __VA_ARGS__)
const std::vector<ParamBinding<ServeParams>> kServeBindings{QBEAM_SERVE_PARAMS(QBEAM_BIND_SERVE)};
const ParamTable<ServeParams> kServeTable{kServeBindings};

constexpr double kCmPerM = 100.0;

/// Log lines for the journal: sd-daemon priority prefixes when stderr is the journal.
void log(int priority, const std::string& line) {
  static const bool journal = std::getenv("JOURNAL_STREAM") != nullptr;
  if (journal) {
    std::cerr << "<" << priority << ">" << line << "\n";
  } else {
    std::cerr << "qbeamd: " << line << "\n";
  }
}
constexpr int kErr = 3;
constexpr int kWarning = 4;
constexpr int kInfo = 6;

/// Sets `key` from text through whichever table declares it (serve.* or the experiment's).
std::optional<std::string> set_key(ServeConfig& config, const std::string& key,
                                   const std::string& text) {
  return kServeTable.find(key) != nullptr ? kServeTable.set(config.serve, key, text)
                                          : experiment_params().set(config.experiment, key, text);
}

/// Sets `key` from a JSON value.
void set_from_json(ServeConfig& config, const std::string& key, const json& value) {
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
    throw UsageError{"config: " + key + ": expected a number, boolean or string"};
  }
  if (auto error = set_key(config, key, text)) {
    throw UsageError{"config: " + *error};
  }
}

void set_from_text(ServeConfig& config, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw UsageError{"--set '" + assignment + "' is not of the form key=value"};
  }
  const std::string key = assignment.substr(0, eq);
  const std::string value = assignment.substr(eq + 1);
  if (auto error = set_key(config, key, value)) {
    throw UsageError{"--set " + *error};
  }
}

std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

/// Moves a file that does not load out of the way, so it is never overwritten silently.
void move_aside(const fs::path& path, const std::string& why) {
  const auto stamp = std::chrono::duration_cast<std::chrono::seconds>(
                         std::chrono::system_clock::now().time_since_epoch())
                         .count();
  const fs::path aside = path.string() + ".corrupt-" + std::to_string(stamp);
  std::error_code ec;
  fs::rename(path, aside, ec);
  log(kErr, path.string() + ": " + why + "; moved to " + aside.string());
}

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
  pthread_attr_setstacksize(&attr, std::size_t{1024} * 1024);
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

void install_and_log(ControlLoop& loop, const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits,
                     Mlp& fitted) {
  const FitReport report = install_learned(loop, q, visits, fitted);
  log(kInfo,
      "policy installed; network fitted (RMSE " + fixed(report.rmse * 180.0 / kPi, 3) + " deg)");
}

void persist(const fs::path& dir, const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits,
             const Mlp* network) {
  try {
    write_file_atomically(dir / "q.json", api::q_table_to_json(q, visits).dump() + "\n");
    if (network != nullptr) {
      write_file_atomically(dir / "network.json", api::network_to_json(*network).dump() + "\n");
    }
  } catch (const std::exception& e) {
    log(kErr, std::string("cannot persist state: ") + e.what());
  }
}

/// The non-real-time side of the loop: drains its rings into a bounded history and the log,
/// installs what a finished session learned, persists it, frees retired objects, and speaks the
/// sd_notify protocol.
class Housekeeper {
 public:
  Housekeeper(ControlLoop& loop, const ServeConfig& config)
      : loop_(loop), config_(config), state_dir_(config.state_dir) {
    watchdog_ = sd_watchdog_enabled(0, &watchdog_usec_) > 0;
  }

  /// Loads q.json and network.json if they are there; a file that does not load is moved aside.
  /// Without a valid network.json the network is refitted from Q.
  void load_saved_state() {
    const fs::path q_file = state_dir_ / "q.json";
    if (!fs::exists(q_file)) {
      return;
    }
    Eigen::MatrixXd q;
    Eigen::MatrixXi visits;
    std::optional<std::string> error;
    try {
      std::ifstream in(q_file);
      error = api::q_table_from_json(json::parse(in), loop_.space().states(),
                                     loop_.space().actions(), q, visits);
    } catch (const std::exception& e) {
      error = e.what();
    }
    if (error) {
      move_aside(q_file, *error);
      return;
    }
    loop_.load_state(q, visits);
    log(kInfo, "loaded Q from " + q_file.string());
    if (auto network = load_network()) {
      install_tabular(loop_, extract_policy(loop_.space(), q, visits));
      fitted_ = std::move(*network);
      install_network(loop_, fitted_);
    } else {
      install_and_log(loop_, q, visits, fitted_);
    }
    have_network_ = true;
  }

  std::optional<Mlp> load_network() {
    const fs::path file = state_dir_ / "network.json";
    if (!fs::exists(file)) {
      return std::nullopt;
    }
    std::string error;
    try {
      std::ifstream in(file);
      if (auto network =
              api::network_from_json(json::parse(in), loop_.space().grid().dims(), error)) {
        log(kInfo, "loaded the network from " + file.string());
        return network;
      }
    } catch (const std::exception& e) {
      error = e.what();
    }
    move_aside(file, error);
    return std::nullopt;
  }

  void tick(std::int64_t now, double wall_period_s) {
    while (auto sample = loop_.telemetry().try_pop()) {
      history_.push_back(*sample);
      if (std::ssize(history_) > config_.serve.history_samples) {
        history_.pop_front();
      }
      if (sample->mode == Mode::kLearn && sample->trial >= 0) {
        record_transition(*sample);
        std::string& csv = trial_rows_[sample->trial];
        if (csv.empty()) {
          csv = "iteration,t_s,position_cm,velocity_cm_s,angle_deg\n";
        }
        std::ostringstream row;
        row << sample->iteration << ',' << fixed(sample->time_s, 4) << ','
            << fixed(sample->position_m * kCmPerM, 3) << ','
            << fixed(sample->velocity_m_s * kCmPerM, 3) << ','
            << fixed(sample->angle_rad * 180.0 / kPi, 3) << '\n';
        csv += row.str();
      }
    }
    while (auto trial = loop_.trial_summaries().try_pop()) {
      write_trial_log(*trial);
    }
    while (auto retired = loop_.retired().try_pop()) {
      delete retired->tabular;  // NOLINT(cppcoreguidelines-owning-memory)
      delete retired->network;  // NOLINT(cppcoreguidelines-owning-memory)
      delete retired->q;        // NOLINT(cppcoreguidelines-owning-memory)
    }
    const LoopStatus status = loop_.status();
    if (status.sessions_completed > sessions_seen_) {
      sessions_seen_ = status.sessions_completed;
      finish_session(status);
    }
    notify(status, now, wall_period_s);
    // Progress on long learning sessions: a line every 10 s.
    if (status.mode == Mode::kLearn && now - last_progress_ > 10'000'000'000) {
      last_progress_ = now;
      log(kInfo, "learning: trial " + std::to_string(status.trial + 1) + " of " +
                     std::to_string(status.trials) + ", iteration " +
                     std::to_string(status.iteration) + " of " +
                     std::to_string(loop_.config().learn.max_iterations) + ", " +
                     std::to_string(status.settled_trials) + " settled so far");
    }
  }

  [[nodiscard]] const Mlp* network() const { return have_network_ ? &fitted_ : nullptr; }

 private:
  /// trials/<session>-<trial>.csv with the trial's samples, and trials/index.csv, both atomic.
  void write_trial_log(const TrialSummary& trial) {
    const std::string ended(kTrialEndNames[static_cast<std::size_t>(trial.ended)]);
    log(kInfo, "trial " + std::to_string(trial.trial + 1) + ": " +
                   std::to_string(trial.iterations) + " iterations, " + ended + " (start " +
                   fixed(trial.start_m * kCmPerM, 1) + " cm)");
    if (trial.trial == 0) {
      ++session_;
    }
    char name[64];  // NOLINT(cppcoreguidelines-avoid-c-arrays)
    std::snprintf(name, sizeof name, "s%04d-t%04d.csv", session_, trial.trial + 1);
    try {
      const fs::path dir = state_dir_ / "trials";
      fs::create_directories(dir);
      write_file_atomically(dir / name, trial_rows_[trial.trial]);
      if (index_.empty()) {
        index_ = fs::exists(dir / "index.csv")
                     ? slurp_file(dir / "index.csv")
                     : "file,session,trial,iterations,ended,return,start_cm\n";
      }
      index_ += std::string(name) + ',' + std::to_string(session_) + ',' +
                std::to_string(trial.trial + 1) + ',' + std::to_string(trial.iterations) + ',' +
                ended + ',' + fixed(trial.trial_return, 1) + ',' +
                fixed(trial.start_m * kCmPerM, 2) + '\n';
      write_file_atomically(dir / "index.csv", index_);
    } catch (const std::exception& e) {
      log(kErr, std::string("cannot write the trial log: ") + e.what());
    }
    trial_rows_.erase(trial.trial);
  }

  static std::string slurp_file(const fs::path& path) {
    std::ifstream in(path);
    std::stringstream buffer;
    buffer << in.rdbuf();
    return buffer.str();
  }

  /// The learner's sample (s, a, R, s') rebuilt from two consecutive periods of a trial, for the
  /// model-based refinement the loop itself does not run.
  void record_transition(const TelemetrySample& sample) {
    const bool follows = have_previous_ && sample.sequence == previous_.sequence + 1 &&
                         sample.trial == previous_.trial &&
                         sample.iteration == previous_.iteration + 1;
    if (follows && config_.experiment.learn.model != ModelUse::kOff) {
      const LearningSpace& space = loop_.space();
      const Observation before{previous_.time_s, previous_.position_m, previous_.velocity_m_s};
      const Observation after{sample.time_s, sample.position_m, sample.velocity_m_s};
      int action = -1;
      for (int a = 0; a < space.actions(); ++a) {
        action = space.action_rad(a) == previous_.angle_rad ? a : action;
      }
      if (action >= 0) {
        // The same reward the learner paid: eq. (7) plus the penalties on the angle taken.
        const double reward = space.reward(before, previous_.angle_rad, angle_before_previous_);
        transitions_.push_back(
            Transition{space.state_of(before), action, reward, space.state_of(after)});
      }
    }
    angle_before_previous_ =
        have_previous_ && sample.trial == previous_.trial ? previous_.angle_rad : 0.0;
    previous_ = sample;
    have_previous_ = true;
  }

  /// learn.model: value iteration on the transition model estimated from every sample so far,
  /// starting from the loop's Q; the refined table goes back into the loop.
  void refine_with_model(Eigen::MatrixXd& q, Eigen::MatrixXi& visits) {
    const auto& learn = config_.experiment.learn;
    QAgent model(loop_.space().states(), loop_.space().actions(), learn, 1);
    for (const auto& t : transitions_) {
      model.update(t.state, t.action, t.reward, t.next_state);
    }
    model.set_q(q);
    const int sweeps = model.model_value_iteration(learn.model_sweeps, learn.model_tolerance);
    q = model.q();
    visits = model.visits();
    Command replace;
    replace.kind = Command::Kind::kReplaceQ;
    replace.q = new Eigen::MatrixXd(q);  // NOLINT(cppcoreguidelines-owning-memory): the loop's
    if (!loop_.post(replace)) {
      delete replace.q;  // NOLINT(cppcoreguidelines-owning-memory)
    }
    log(kInfo, "model: value iteration on " + std::to_string(transitions_.size()) + " samples, " +
                   std::to_string(sweeps) + " sweeps");
  }

  void finish_session(const LoopStatus& status) {
    Eigen::MatrixXd q;
    Eigen::MatrixXi visits;
    std::uint64_t version = 0;
    loop_.copy_q(q, visits, version);
    if (config_.experiment.learn.model != ModelUse::kOff) {
      refine_with_model(q, visits);
    }
    log(kInfo, "learning session done: " + std::to_string(status.settled_trials) + " of " +
                   std::to_string(status.trials) + " trials settled");
    install_and_log(loop_, q, visits, fitted_);
    have_network_ = true;
    persist(state_dir_, q, visits, &fitted_);
    Command after;
    after.kind = Command::Kind::kSetMode;
    after.mode = config_.serve.after_learning;
    loop_.post(after);
  }

  void notify(const LoopStatus& status, std::int64_t now, double wall_period_s) {
    if (!ready_ && loop_.heartbeat_ns() != 0) {
      ready_ = true;
      sd_notify(0, "READY=1");
    }
    if (status.mode != last_mode_) {
      last_mode_ = status.mode;
      const std::string line =
          "STATUS=mode " + std::string(kModeNames[static_cast<std::size_t>(status.mode)]);
      sd_notify(0, line.c_str());
    }
    // WATCHDOG=1 at half the interval, and only while the loop's heartbeat is fresh.
    const bool fresh = now - loop_.heartbeat_ns() <
                       static_cast<std::int64_t>(std::max(0.5, 20 * wall_period_s) * 1e9);
    if (watchdog_ && fresh && now - last_ping_ > static_cast<std::int64_t>(watchdog_usec_) * 500) {
      sd_notify(0, "WATCHDOG=1");
      last_ping_ = now;
    }
  }

  ControlLoop& loop_;
  const ServeConfig& config_;
  fs::path state_dir_;
  std::deque<TelemetrySample> history_;
  Mlp fitted_;
  bool have_network_ = false;
  bool ready_ = false;
  bool watchdog_ = false;
  std::uint64_t watchdog_usec_ = 0;
  std::int64_t last_ping_ = 0;
  int sessions_seen_ = 0;
  Mode last_mode_ = Mode::kIdle;
  std::int64_t last_progress_ = 0;
  struct Transition {
    int state;
    int action;
    double reward;
    int next_state;
  };
  std::vector<Transition> transitions_;
  TelemetrySample previous_;
  bool have_previous_ = false;
  double angle_before_previous_ = 0.0;
  std::map<std::int32_t, std::string> trial_rows_;  ///< samples of trials not yet ended
  int session_ = 0;
  std::string index_;
};

}  // namespace

const ParamTable<ServeParams>& serve_params() { return kServeTable; }

ServeConfig build_serve_config(const ServeOptions& options) {
  ServeConfig config;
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
  std::string preset = options.preset.value_or(file.value("preset", std::string("paper")));
  if (auto error = apply_preset(config.experiment, preset)) {
    throw UsageError{"preset: " + *error};
  }
  config.preset = preset;
  for (const auto& [key, value] : file.items()) {
    if (key == "preset") {
      continue;
    }
    if (key == "state_dir") {
      if (!value.is_string()) {
        throw UsageError{"config: state_dir: expected a string"};
      }
      config.state_dir = value.get<std::string>();
      continue;
    }
    if (kServeTable.find(key) == nullptr && experiment_params().find(key) == nullptr) {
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
  return config;
}

int run_serve_command(const ServeOptions& options) {
  const ServeConfig config = build_serve_config(options);
  const fs::path state_dir = config.state_dir;
  std::error_code ec;
  fs::create_directories(state_dir, ec);
  if (ec) {
    throw UsageError{"state directory " + state_dir.string() + ": " + ec.message()};
  }

  // SIGTERM and SIGINT are taken by sigtimedwait below; every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  const ExperimentConfig& experiment = config.experiment;
  ControlLoop loop(
      experiment, std::make_unique<SimPlant>(
                      experiment, derive_seed(static_cast<std::uint64_t>(experiment.run.seed), 3)));
  Housekeeper keeper(loop, config);
  keeper.load_saved_state();

  if (config.serve.lock_memory && mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    log(kWarning,
        std::string("mlockall failed (") + std::strerror(errno) + "); the loop may page-fault");
  }
  const double wall_period_s = experiment.learn.period_s / config.serve.sim_speed;
  std::pair<ControlLoop*, double> job{&loop, wall_period_s};
  const RtThread rt = start_rt_thread(job, config.serve);
  if (!rt.warning.empty()) {
    log(kWarning, rt.warning);
  }
  log(kInfo, "serving preset " + config.preset + " on the simulated plant: period " +
                 fixed(experiment.learn.period_s, 4) + " s at sim speed " +
                 fixed(config.serve.sim_speed, 1) +
                 (rt.realtime ? ", SCHED_FIFO" : ", SCHED_OTHER") + "; state in " +
                 state_dir.string());

  Command start;
  start.kind = config.serve.start_mode == Mode::kLearn ? Command::Kind::kStartLearning
                                                       : Command::Kind::kSetMode;
  start.mode = config.serve.start_mode;
  start.count = experiment.learn.trials;
  loop.post(start);

  // Housekeeping: every 10 ms drain the loop's rings, follow the session, feed the watchdog.
  const std::int64_t started = monotonic_ns();
  const auto duration_ns = static_cast<std::int64_t>(config.serve.duration_s * 1e9);
  int exit_signal = 0;
  while (true) {
    timespec tick{0, 10'000'000};
    const int sig = sigtimedwait(&signals, nullptr, &tick);
    if (sig == SIGTERM || sig == SIGINT) {
      exit_signal = sig;
      break;
    }
    const std::int64_t now = monotonic_ns();
    if (duration_ns > 0 && now - started >= duration_ns) {
      break;
    }
    keeper.tick(now, wall_period_s);
  }

  // Shutdown: level the beam, stop the loop, persist what was learned.
  sd_notify(0, "STOPPING=1");
  Command level;
  level.kind = Command::Kind::kSetMode;
  level.mode = Mode::kIdle;
  loop.post(level);
  std::this_thread::sleep_for(std::chrono::duration<double>(std::min(0.2, 3 * wall_period_s)));
  loop.request_stop();
  pthread_join(rt.thread, nullptr);
  Eigen::MatrixXd q;
  Eigen::MatrixXi visits;
  std::uint64_t version = 0;
  loop.copy_q(q, visits, version);
  persist(state_dir, q, visits, keeper.network());
  const LoopStatus status = loop.status();
  log(kInfo, std::string("stopped") +
                 (exit_signal != 0 ? std::string(" on ") + strsignal(exit_signal) : "") +
                 " after " + std::to_string(status.periods) + " periods, " +
                 std::to_string(status.overruns) + " overruns; wake-up latency p99 " +
                 fixed(status.wakeup.quantile_us(0.99), 0) + " us, max " +
                 std::to_string(status.wakeup.max_ns / 1000) + " us");
  return 0;
}

}  // namespace qbeam::daemon
