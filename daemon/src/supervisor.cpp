// The housekeeping half of the Supervisor: runs on serve's main thread every 10 ms.
#include "supervisor.hpp"

#include <sys/statvfs.h>
#include <systemd/sd-daemon.h>

#include <chrono>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "experiment_report.hpp"
#include "log.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/experiment.hpp"
#include "text_format.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr double kCmPerM = 100.0;
constexpr double kDegPerRad = 180.0 / kPi;
constexpr const char* kIndexHeader = "file,session,trial,iterations,ended,return,start_cm\n";

std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

std::string slurp_file(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

/// Moves a file that does not load out of the way, so it is never overwritten silently.
void move_aside(const fs::path& path, const std::string& why) {
  const auto stamp = std::chrono::duration_cast<std::chrono::seconds>(
                         std::chrono::system_clock::now().time_since_epoch())
                         .count();
  const fs::path aside = path.string() + ".corrupt-" + std::to_string(stamp);
  std::error_code ec;
  fs::rename(path, aside, ec);
  log(kLogErr, path.string() + ": " + why + "; moved to " + aside.string());
}

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream fields(line);
  std::string field;
  while (std::getline(fields, field, ',')) {
    cells.push_back(field);
  }
  return cells;
}

}  // namespace

Supervisor::Supervisor(ControlLoop& loop, const ServeConfig& config)
    : loop_(loop),
      fixed_(config),
      state_dir_(config.state_dir),
      started_ns_(monotonic_ns()),
      config_(config) {
  watchdog_ = sd_watchdog_enabled(0, &watchdog_usec_) > 0;
  sessions_posted_ = static_cast<std::uint64_t>(loop_.status().sessions_started);
}

void Supervisor::load_saved_state() {
  // Temporary files of writes a crash interrupted: the real files are whole (written by rename).
  for (const fs::path& dir : {state_dir_, state_dir_ / "trials"}) {
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      if (entry.path().filename().string().find(".tmp.") != std::string::npos) {
        fs::remove(entry.path(), ec);
      }
    }
  }
  load_trial_index();
  const fs::path q_file = state_dir_ / "q.json";
  if (!fs::exists(q_file)) {
    return;
  }
  Eigen::MatrixXd q;
  Eigen::MatrixXi visits;
  std::optional<std::string> error;
  try {
    std::ifstream in(q_file);
    error = api::q_table_from_json(json::parse(in), loop_.space().states(), loop_.space().actions(),
                                   q, visits);
  } catch (const std::exception& e) {
    error = e.what();
  }
  if (error) {
    move_aside(q_file, *error);
    return;
  }
  loop_.load_state(q, visits);
  log(kLogInfo, "loaded Q from " + q_file.string());
  if (auto network = load_network()) {
    install_tabular(loop_, extract_policy(loop_.space(), q, visits));
    install_network(loop_, *network);
    set_network(*network, api::network_to_json(*network).dump());
  } else if ((visits.array() > 0).any()) {
    Mlp fitted;
    const FitReport report = install_learned(loop_, q, visits, fitted);
    set_network(fitted, api::network_to_json(fitted).dump());
    log(kLogInfo,
        "policy installed; network fitted (RMSE " + fixed(report.rmse * kDegPerRad, 3) + " deg)");
  }
}

std::optional<Mlp> Supervisor::load_network() {
  const fs::path file = state_dir_ / "network.json";
  if (!fs::exists(file)) {
    return std::nullopt;
  }
  std::string error;
  try {
    std::ifstream in(file);
    if (auto network =
            api::network_from_json(json::parse(in), loop_.space().grid().dims(), error)) {
      log(kLogInfo, "loaded the network from " + file.string());
      return network;
    }
  } catch (const std::exception& e) {
    error = e.what();
  }
  move_aside(file, error);
  return std::nullopt;
}

/// trials/index.csv and trials/sessions.json, so that session and trial numbers carry on across
/// restarts and the API lists earlier trials.
void Supervisor::load_trial_index() {
  const fs::path dir = state_dir_ / "trials";
  const fs::path index = dir / "index.csv";
  const std::lock_guard<std::mutex> lock(mutex_);
  if (fs::exists(index)) {
    std::istringstream in(slurp_file(index));
    std::string line;
    std::getline(in, line);
    if (line + "\n" != kIndexHeader) {
      move_aside(index, "not a trial index (header '" + line + "')");
    } else {
      index_ = std::string(kIndexHeader);
      while (std::getline(in, line)) {
        const auto cells = split_csv_line(line);
        try {
          if (cells.size() != 7 || cells[0].size() != 15) {
            throw std::invalid_argument("7 fields");
          }
          TrialRecord r{cells[0].substr(0, 11),
                        std::stoi(cells[1]),
                        std::stoi(cells[2]),
                        std::stoi(cells[3]),
                        cells[4],
                        std::stod(cells[5]),
                        std::stod(cells[6])};
          trials_.push_back(r);
          index_ += line + "\n";
        } catch (const std::exception&) {
          log(kLogWarning, index.string() + ": skipped a malformed line: " + line);
        }
      }
    }
  }
  const fs::path sessions = dir / "sessions.json";
  if (fs::exists(sessions)) {
    try {
      const json doc = json::parse(slurp_file(sessions));
      for (const auto& s : doc.at("sessions")) {
        SessionRecord r;
        r.id = s.at("id").get<int>();
        r.state = s.at("state").get<std::string>();
        r.state = r.state == "running" || r.state == "pending" ? "stopped" : r.state;
        r.trials = s.at("trials").get<int>();
        r.seed = s.at("seed").get<std::uint64_t>();
        r.max_iterations = s.at("max_iterations").get<int>();
        r.settle_iterations = s.at("settle_iterations").get<int>();
        r.started_at = s.at("started_at").get<std::string>();
        r.ended_trials = s.at("ended_trials").get<int>();
        r.settled_trials = s.at("settled_trials").get<int>();
        sessions_.push_back(r);
      }
    } catch (const std::exception& e) {
      sessions_.clear();
      move_aside(sessions, e.what());
    }
  }
  // Sessions the index knows but sessions.json does not (older state directories).
  for (const auto& t : trials_) {
    if (sessions_.empty() || sessions_.back().id < t.session) {
      SessionRecord r;
      r.id = t.session;
      r.state = "stopped";
      sessions_.push_back(r);
    }
  }
}

void Supervisor::drain() {
  // Trial ends first, then the samples: the loop pushes a trial's end after its last sample, so
  // every sample of the trials taken here is in the telemetry ring by now.
  std::vector<TrialSummary> ended;
  while (auto trial = loop_.trial_summaries().try_pop()) {
    ended.push_back(*trial);
  }
  std::vector<TelemetrySample> samples;
  samples.reserve(1024);
  while (auto sample = loop_.telemetry().try_pop()) {
    samples.push_back(*sample);
  }
  take_samples(samples);
  for (const auto& trial : ended) {
    record_trial(trial);
  }
}

void Supervisor::tick(std::int64_t now, double wall_period_s) {
  drain();
  while (auto retired = loop_.retired().try_pop()) {
    delete retired->tabular;  // NOLINT(cppcoreguidelines-owning-memory)
    delete retired->network;  // NOLINT(cppcoreguidelines-owning-memory)
    delete retired->q;        // NOLINT(cppcoreguidelines-owning-memory)
    delete retired->visits;   // NOLINT(cppcoreguidelines-owning-memory)
  }
  const LoopStatus status = loop_.status();
  drain();  // a trial that ended just before this snapshot is in the rings now: record it first
  follow_sessions(status);
  notify(status, now, wall_period_s);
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
  if (status.mode == Mode::kLearn && now - last_progress_ > 10'000'000'000) {
    last_progress_ = now;
    log(kLogInfo, "learning: trial " + std::to_string(status.trial + 1) + " of " +
                      std::to_string(status.trials) + ", iteration " +
                      std::to_string(status.iteration) + " of " +
                      std::to_string(status.max_iterations) + ", " +
                      std::to_string(status.settled_trials) + " settled so far");
  }
}

void Supervisor::start_pending(const LoopStatus& status) {
  const Mode mode = *pending_start_;
  if (mode == Mode::kIdle) {
    pending_start_.reset();
    return;
  }
  if (!status.plant_ready) {
    if (!waiting_logged_) {
      waiting_logged_ = true;
      log(kLogInfo, "waiting for the plant before entering " +
                        std::string(kModeNames[static_cast<std::size_t>(mode)]));
    }
    return;
  }
  if (mode == Mode::kLearn) {
    try {
      start_session(SessionRequest{});
    } catch (const std::exception& e) {
      const auto* refused = dynamic_cast<const api::ApiError*>(&e);
      if (refused != nullptr && refused->code() == "plant_not_ready") {
        return;  // the link went down again in between: still waiting
      }
      log(kLogErr, std::string("cannot start learning: ") + e.what());
    }
    pending_start_.reset();
    return;
  }
  pending_start_.reset();
  Command start;
  start.kind = Command::Kind::kSetMode;
  start.mode = mode;
  loop_.post(start);
}

void Supervisor::take_samples(std::vector<TelemetrySample>& samples) {
  if (samples.empty()) {
    return;
  }
  for (const auto& s : samples) {
    if (s.mode == Mode::kLearn && s.trial >= 0) {
      record_transition(s);
    }
  }
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& sample : samples) {
      history_.push_back(sample);
      if (std::ssize(history_) > config_.serve.history_samples) {
        history_.pop_front();
      }
      newest_sequence_ = sample.sequence;
      if (sample.mode == Mode::kLearn && sample.trial >= 0) {
        std::string& csv = trial_rows_[sample.trial];
        if (csv.empty()) {
          csv = "iteration,t_s,position_cm,velocity_cm_s,angle_deg\n";
        }
        csv += std::to_string(sample.iteration) + ',' + fixed(sample.time_s, 4) + ',' +
               fixed(sample.position_m * kCmPerM, 3) + ',' +
               fixed(sample.velocity_m_s * kCmPerM, 3) + ',' +
               fixed(sample.angle_rad * kDegPerRad, 3) + '\n';
      }
    }
  }
  telemetry_cv_.notify_all();
}

/// trials/<session>-<trial>.csv with the trial's samples, and trials/index.csv, both atomic.
void Supervisor::record_trial(const TrialSummary& trial) {
  // Q first: the loop published it at the trial's end, before it pushed the summary; the records
  // that say the trial ended are written after it, so a crash never leaves a trial on record
  // whose updates are not on disk.
  persist_learning();
  const std::string ended(kTrialEndNames[static_cast<std::size_t>(trial.ended)]);
  log(kLogInfo, "trial " + std::to_string(trial.trial + 1) + ": " +
                    std::to_string(trial.iterations) + " iterations, " + ended + " (start " +
                    fixed(trial.start_m * kCmPerM, 1) + " cm)");
  std::string rows;
  std::string index;
  std::string id;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (sessions_.empty() || sessions_.back().state != "running") {
      // A session the API did not start (should not happen): give it a record all the same.
      SessionRecord r;
      r.id = sessions_.empty() ? 1 : sessions_.back().id + 1;
      r.state = "running";
      r.trials = loop_.status().trials;
      sessions_.push_back(r);
    }
    SessionRecord& session = sessions_.back();
    std::array<char, 32> name{};
    std::snprintf(name.data(), name.size(), "s%04d-t%04d", session.id, trial.trial + 1);
    id = name.data();
    const TrialRecord record{id,    session.id,         trial.trial + 1,        trial.iterations,
                             ended, trial.trial_return, trial.start_m * kCmPerM};
    trials_.push_back(record);
    ++session.ended_trials;
    session.settled_trials += trial.ended == TrialEnd::kSettled ? 1 : 0;
    rows = std::move(trial_rows_[trial.trial]);
    trial_rows_.erase(trial.trial);
    if (index_.empty()) {
      index_ = kIndexHeader;
    }
    index_ += id + ".csv," + std::to_string(record.session) + ',' + std::to_string(record.trial) +
              ',' + std::to_string(record.iterations) + ',' + ended + ',' +
              fixed(record.trial_return, 1) + ',' + fixed(record.start_cm, 2) + '\n';
    index = index_;
    write_sessions_locked();
  }
  // The logs give way to Q and the network: below the reserve they pause (Q was saved above).
  if (!room_for_logs()) {
    return;
  }
  const fs::path dir = state_dir_ / "trials";
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (save(dir / (id + ".csv"), rows, "trial_logs")) {
    (void)save(dir / "index.csv", index, "trial_logs");
  }
}

bool Supervisor::room_for_logs() {
  struct statvfs fs_stat {};
  const double reserve = fixed_.serve.state_reserve_bytes;
  if (reserve <= 0.0 || ::statvfs(state_dir_.c_str(), &fs_stat) != 0) {
    return true;  // no reserve asked, or nothing to tell: write, and let a failure say so
  }
  const double free_bytes =
      static_cast<double>(fs_stat.f_bavail) * static_cast<double>(fs_stat.f_frsize);
  const bool room = free_bytes >= reserve;
  const std::lock_guard<std::mutex> lock(mutex_);
  if (!room && !persistence_.logs_paused) {
    const std::string why = "trial logs paused: " + fixed(free_bytes / 1024.0, 0) +
                            " KiB free on the state directory, below the reserve of " +
                            fixed(reserve / 1024.0, 0) + " KiB kept for Q and the network";
    log(kLogWarning, why);
    mark_unsaved_locked("trial_logs", why);  // skipped on purpose: not a failed write
  } else if (room && persistence_.logs_paused) {
    log(kLogInfo, "trial logs resumed: " + fixed(free_bytes / 1024.0, 0) + " KiB free");
  }
  persistence_.logs_paused = !room;
  return room;
}

bool Supervisor::save(const fs::path& path, const std::string& text, const char* what) {
  std::string error;
  try {
    write_file_atomically(path, text);
  } catch (const std::exception& e) {
    error = e.what();
    log(kLogErr, std::string("cannot save ") + what + ": " + error);
  }
  const std::lock_guard<std::mutex> lock(mutex_);
  note_save_locked(what, error);
  return error.empty();
}

void Supervisor::note_save_locked(const char* what, const std::string& error) {
  PersistenceHealth& h = persistence_;
  if (error.empty()) {
    if (h.unsaved.erase(what) > 0 && h.unsaved.empty()) {
      h.failing_since.clear();
      log(kLogInfo, std::string("saving again: ") + what + " written");
    }
    return;
  }
  ++h.failures;
  mark_unsaved_locked(what, error);
}

void Supervisor::mark_unsaved_locked(const char* what, const std::string& why) {
  PersistenceHealth& h = persistence_;
  if (h.unsaved.empty()) {
    h.failing_since = utc_timestamp();
  }
  h.unsaved.insert(what);
  h.last_error = why;
}

json Supervisor::persistence_json_locked() const {
  const PersistenceHealth& h = persistence_;
  json unsaved = json::array();
  for (const auto& item : h.unsaved) {
    unsaved.push_back(item);
  }
  const bool ok = h.unsaved.empty() && h.writable;
  return json{{"ok", ok},
              {"state", ok ? "ok" : "failing"},
              {"since", h.failing_since.empty() ? json(nullptr) : json(h.failing_since)},
              {"last_error", h.last_error.empty() ? json(nullptr) : json(h.last_error)},
              {"unsaved", unsaved},
              {"failures", h.failures},
              {"writable", h.writable},
              {"logs_paused", h.logs_paused},
              {"reserve_kb", fixed_.serve.state_reserve_bytes / 1024.0}};
}

void Supervisor::set_state_unwritable(const std::string& error) {
  const std::lock_guard<std::mutex> lock(mutex_);
  persistence_.writable = false;
  persistence_.last_error = error;
  persistence_.failing_since = utc_timestamp();
}

void Supervisor::write_sessions_locked() {
  json list = json::array();
  for (const auto& s : sessions_) {
    list.push_back(session_json(s));
  }
  std::string error;
  try {
    const fs::path dir = state_dir_ / "trials";
    fs::create_directories(dir);
    write_file_atomically(dir / "sessions.json",
                          json{{"format", "qbeam-sessions-1"}, {"sessions", list}}.dump(1) + "\n");
  } catch (const std::exception& e) {
    error = e.what();
    log(kLogErr, std::string("cannot save sessions: ") + error);
  }
  note_save_locked("sessions", error);
}

void Supervisor::follow_sessions(const LoopStatus& status) {
  if (status.sessions_completed > completed_seen_) {
    completed_seen_ = status.sessions_completed;
    finish_session(status);
    return;
  }
  note_stopped(status);
}

bool Supervisor::stopped_now_locked(const LoopStatus& status) const {
  if (sessions_.empty() || sessions_.back().state != "running") {
    return false;
  }
  const SessionRecord& s = sessions_.back();
  const bool began = static_cast<std::uint64_t>(status.sessions_started) >= s.ordinal;
  return began && status.mode != Mode::kLearn && status.sessions_completed == s.completed_before;
}

void Supervisor::note_stopped(const LoopStatus& status) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (!stopped_now_locked(status)) {
      return;
    }
  }
  // The loop published Q when it left learning (a stop, a mode change, a fault): on disk before
  // the record says "stopped".
  persist_learning();
  const std::lock_guard<std::mutex> lock(mutex_);
  if (!stopped_now_locked(status)) {
    return;  // another thread recorded it meanwhile
  }
  SessionRecord& s = sessions_.back();
  s.state = "stopped";  // by a stop, a mode change, the emergency stop or a plant fault
  write_sessions_locked();
  log(kLogInfo,
      "learning session " + std::to_string(s.id) + " stopped after " +
          std::to_string(s.ended_trials) + " trials" +
          (status.fault != Fault::kNone
               ? std::string(" (") +
                     std::string(kFaultNames[static_cast<std::size_t>(status.fault)]) + ")"
               : std::string()));
}

/// The learner's sample (s, a, R, s') rebuilt from two consecutive periods of a trial, for the
/// model-based refinement the loop itself does not run.
void Supervisor::record_transition(const TelemetrySample& sample) {
  const bool follows = have_previous_ && sample.sequence == previous_.sequence + 1 &&
                       sample.trial == previous_.trial &&
                       sample.iteration == previous_.iteration + 1;
  if (follows && fixed_.experiment.learn.model != ModelUse::kOff) {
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
void Supervisor::refine_with_model(Eigen::MatrixXd& q, Eigen::MatrixXi& visits) {
  const auto& learn = fixed_.experiment.learn;  // model.* keys are fixed while running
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
  if (loop_.post(replace) == 0) {
    delete replace.q;  // NOLINT(cppcoreguidelines-owning-memory)
  }
  log(kLogInfo, "model: value iteration on " + std::to_string(transitions_.size()) + " samples, " +
                    std::to_string(sweeps) + " sweeps");
}

void Supervisor::finish_session(const LoopStatus& status) {
  auto [q, visits, version] = q_snapshot();
  if (fixed_.experiment.learn.model != ModelUse::kOff) {
    refine_with_model(q, visits);
  }
  log(kLogInfo, "learning session done: " + std::to_string(status.settled_trials) + " of " +
                    std::to_string(status.trials) + " trials settled");
  Mlp fitted;
  const FitReport report = install_learned(loop_, q, visits, fitted);
  log(kLogInfo,
      "policy installed; network fitted (RMSE " + fixed(report.rmse * kDegPerRad, 3) + " deg)");
  std::string document = api::network_to_json(fitted).dump();
  persist_q(q, visits);
  persist_network(document);
  set_network(fitted, std::move(document));
  // The after-learning mode is queued before the session reads "completed": a client that saw
  // "completed" and then sets a mode queues its command behind this one, never ahead of it.
  const std::lock_guard<std::mutex> lock(mutex_);
  Command next;
  next.kind = Command::Kind::kSetMode;
  next.mode = config_.serve.after_learning;
  loop_.post(next);
  if (!sessions_.empty() && sessions_.back().state == "running") {
    sessions_.back().state = "completed";
    write_sessions_locked();
  }
}

void Supervisor::set_network(const Mlp& network, std::string document) {
  const std::lock_guard<std::mutex> lock(mutex_);
  network_ = network;
  network_document_ = std::move(document);
}

void Supervisor::persist_learning() {
  // Under the lock the snapshot and the write are one step: whichever thread writes last writes
  // the newest table.
  const std::lock_guard<std::mutex> lock(persist_mutex_);
  auto [q, visits, version] = q_snapshot();
  write_q_file(q, visits);
}

void Supervisor::persist_q(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
  const std::lock_guard<std::mutex> lock(persist_mutex_);
  write_q_file(q, visits);
}

void Supervisor::write_q_file(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
  // A failure keeps the last good file (the write is atomic) and is retried at the next trial end.
  (void)save(state_dir_ / "q.json", api::q_table_to_json(q, visits).dump() + "\n", "q");
}

void Supervisor::persist_network(const std::string& document) {
  (void)save(state_dir_ / "network.json", document + "\n", "network");
}

void Supervisor::persist_all() {
  persist_learning();
  std::string document;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    document = network_document_;
    if (!sessions_.empty() && sessions_.back().state == "running") {
      sessions_.back().state = "stopped";
      write_sessions_locked();
    }
  }
  if (!document.empty()) {
    persist_network(document);
  }
}

void Supervisor::shut_down() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    shutting_down_ = true;
  }
  closing_.store(true);
  telemetry_cv_.notify_all();
}

void Supervisor::notify(const LoopStatus& status, std::int64_t now, double wall_period_s) {
  if (!ready_ && loop_.heartbeat_ns() != 0) {
    ready_ = true;
    sd_notify(0, "READY=1");
  }
  std::string line =
      "STATUS=mode " + std::string(kModeNames[static_cast<std::size_t>(status.mode)]);
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (!persistence_.unsaved.empty()) {
      std::string items;
      for (const auto& item : persistence_.unsaved) {
        items += (items.empty() ? "" : ", ") + item;
      }
      line += "; not saving " + items + ": " + persistence_.last_error;
    } else if (!persistence_.writable) {
      line += "; the state directory is not writable: nothing learned is saved";
    }
  }
  if (line != last_status_line_) {
    last_status_line_ = line;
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

}  // namespace qbeam::daemon
