// The REST half of the Supervisor: what each route means, on the server's threads. Nothing here
// waits on the loop except by polling its published status.
#include <algorithm>
#include <array>
#include <cmath>
#include <ctime>
#include <fstream>
#include <sstream>
#include <thread>

#include "experiment_report.hpp"
#include "log.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/api/metrics_writer.hpp"
#include "qbeam/core/experiment.hpp"
#include "supervisor.hpp"
#include "text_format.hpp"

#ifndef QBEAM_VERSION
#define QBEAM_VERSION "unknown"
#endif

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;
using api::ApiError;
using nlohmann::json;

constexpr double kCmPerM = 100.0;
constexpr double kDegPerRad = 180.0 / kPi;

/// Keys PATCH /config may change while the daemon runs; they take effect with the next session.
constexpr std::array<std::string_view, 5> kRuntimeKeys{
    "learn.trials", "learn.max_iterations", "learn.settle_iterations", "serve.after_learning",
    "serve.history_samples"};

std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

const char* mode_name(Mode mode) { return kModeNames[static_cast<std::size_t>(mode)].data(); }

json latency_json(const rt::LatencyHistogram<kHistogramBuckets>& h) {
  return json{{"samples", h.samples},
              {"p50", h.quantile_us(0.5)},
              {"p99", h.quantile_us(0.99)},
              {"p999", h.quantile_us(0.999)},
              {"max", static_cast<double>(h.max_ns) / 1e3},
              {"mean", h.mean_us()},
              {"over_range", h.overflow}};
}

/// The request object must hold only `allowed` keys.
void only_keys(const json& body, std::initializer_list<std::string_view> allowed) {
  if (!body.is_object()) {
    throw ApiError(400, "invalid_body", "the body must be a JSON object");
  }
  for (const auto& [key, value] : body.items()) {
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      std::string list;
      for (auto a : allowed) {
        list.append(list.empty() ? "" : ", ").append(a);
      }
      std::string message = key;
      message.append(": not a field of this request (fields: ").append(list).append(")");
      throw ApiError(400, "unknown_field", message);
    }
  }
}

/// A whole number field in [lo, hi], or `fallback` when absent.
std::int64_t int_field(const json& body, const char* key, std::int64_t fallback, std::int64_t lo,
                       std::int64_t hi) {
  if (!body.contains(key)) {
    return fallback;
  }
  const json& v = body.at(key);
  if (!v.is_number_integer() || v.get<std::int64_t>() < lo || v.get<std::int64_t>() > hi) {
    throw ApiError(400, "invalid_field",
                   std::string(key) + ": expected a whole number from " + std::to_string(lo) +
                       " to " + std::to_string(hi));
  }
  return v.get<std::int64_t>();
}

double number_field(const json& body, const char* key, double lo, double hi) {
  const json& v = body.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < lo ||
      v.get<double>() > hi) {
    throw ApiError(
        400, "invalid_field",
        std::string(key) + ": expected a number from " + fixed(lo, 1) + " to " + fixed(hi, 1));
  }
  return v.get<double>();
}

bool valid_trial_id(const std::string& id) {
  // sNNNN-tNNNN
  if (id.size() != 11 || id[0] != 's' || id[5] != '-' || id[6] != 't') {
    return false;
  }
  const auto digit = [&id](std::size_t i) {
    return std::isdigit(static_cast<unsigned char>(id[i])) != 0;
  };
  return std::ranges::all_of(std::array<std::size_t, 8>{1, 2, 3, 4, 7, 8, 9, 10}, digit);
}

}  // namespace

// --- helpers ---

std::string utc_timestamp() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  std::array<char, 32> text{};
  std::strftime(text.data(), text.size(), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text.data();
}

void Supervisor::refuse_when_closing() const {
  if (closing_.load()) {
    throw ApiError(503, "shutting_down", "the daemon is shutting down; the beam is level");
  }
}

std::uint64_t Supervisor::post(const Command& command) {
  if (command.kind != Command::Kind::kEstop) {
    refuse_when_closing();
  }
  const std::uint64_t ticket = loop_.post(command);
  if (ticket == 0) {
    throw ApiError(503, "busy", "the control loop's command queue is full; try again");
  }
  return ticket;
}

bool Supervisor::wait_for(const std::function<bool(const LoopStatus&)>& done) const {
  // A command is applied at the start of the next period and published at once.
  const double period_s = std::max(loop_.status().wall_period_s, 0.001);
  const auto timeout = std::chrono::duration<double>(std::max(2.0, 4 * period_s));
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    if (done(loop_.status())) {
      return true;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

std::optional<LoopStatus> Supervisor::wait_applied(std::uint64_t ticket) const {
  std::optional<LoopStatus> seen;
  wait_for([&](const LoopStatus& st) {
    if (st.applied_ticket < ticket) {
      return false;
    }
    seen = st;
    return true;
  });
  return seen;
}

Supervisor::QSnapshot Supervisor::q_snapshot() const {
  QSnapshot out;
  out.version = loop_.read_q(out.q, out.visits);
  return out;
}

std::optional<Supervisor::QSnapshot> Supervisor::wait_for_q_after(std::uint64_t version) const {
  QSnapshot out;
  const bool published = wait_for([&](const LoopStatus&) {
    out.version = version;
    return loop_.try_read_q(out.q, out.visits, out.version) == rt::ReadOutcome::kCopied;
  });
  return published ? std::optional<QSnapshot>(std::move(out)) : std::nullopt;
}

void Supervisor::refuse_while_learning(const char* what) const {
  if (loop_.status().mode == Mode::kLearn) {
    throw ApiError(409, "learning",
                   std::string(what) +
                       " is refused while a learning session runs; "
                       "POST /api/v1/trials/stop first");
  }
}

void Supervisor::refuse_unless_plant_ready(const char* what) const {
  if (loop_.status().plant_ready) {
    return;
  }
  const json plant = loop_.plant().describe();
  std::string why = "the plant is not ready";
  if (plant.contains("link") && plant.at("link") != "up") {
    why = "the rig's link is " + plant.at("link").get<std::string>();
    if (plant.contains("last_error") && plant.at("last_error").is_string()) {
      why += " (" + plant.at("last_error").get<std::string>() + ")";
    }
  } else if (plant.contains("adc") && plant.at("adc").is_null()) {
    why = "no sensor report has arrived yet";
  }
  throw ApiError(409, "plant_not_ready", std::string(what) + " is refused: " + why);
}

void Supervisor::set_calibration_state(const Calibration& calibration, bool saved) {
  const std::lock_guard<std::mutex> lock(mutex_);
  calibration_ = calibration;
  calibration_saved_ = saved;
}

json Supervisor::calibration() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return json{{"calibration", calibration_to_json(calibration_)},
              {"source", calibration_saved_ ? "saved" : "default"},
              {"plant", loop_.plant().name()}};
}

json Supervisor::put_calibration(const json& document) {
  const auto& plant = loop_.config().plant;
  Calibration calibration;
  try {
    calibration = calibration_from_json(document, plant.beam_length_m, plant.angle_limit_rad);
  } catch (const std::invalid_argument& e) {
    throw ApiError(400, "invalid_calibration", e.what());
  }
  const std::lock_guard<std::mutex> lock(mutex_);
  try {
    write_file_atomically(state_dir_ / "calibration.json",
                          calibration_to_json(calibration).dump(2) + "\n");
  } catch (const std::exception& e) {
    throw ApiError(500, "persist_failed", e.what());
  }
  calibration_ = calibration;
  calibration_saved_ = true;
  loop_.plant().set_calibration(calibration);
  log(kLogInfo, "calibration replaced through the API");
  return json{{"calibration", calibration_to_json(calibration)},
              {"source", "saved"},
              {"plant", loop_.plant().name()}};
}

json Supervisor::session_json(const SessionRecord& s) {
  return json{{"id", s.id},
              {"state", s.state},
              {"trials", s.trials},
              {"seed", s.seed},
              {"max_iterations", s.max_iterations},
              {"settle_iterations", s.settle_iterations},
              {"started_at", s.started_at},
              {"ended_trials", s.ended_trials},
              {"settled_trials", s.settled_trials}};
}

// --- status and config ---

json Supervisor::status() {
  const LoopStatus st = loop_.status();
  const LoopLatency latency = loop_.latency();
  const auto& learn = loop_.config().learn;
  json session = nullptr;
  json ended = json::array();
  json persistence;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    persistence = persistence_json_locked();
    if (!sessions_.empty()) {
      session = session_json(sessions_.back());
      for (auto it = trials_.rbegin(); it != trials_.rend() && it->session == sessions_.back().id;
           ++it) {
        ended.push_back(
            json{{"trial", it->trial}, {"iterations", it->iterations}, {"ended", it->ended}});
      }
      std::reverse(ended.begin(), ended.end());
    }
  }
  const bool learning = st.mode == Mode::kLearn;
  return json{
      {"version", QBEAM_VERSION},
      {"uptime_s", static_cast<double>(monotonic_ns() - started_ns_) / 1e9},
      {"mode", mode_name(st.mode)},
      {"setpoint_cm", st.setpoint_m * kCmPerM},
      {"learned_setpoint_cm", learn.setpoint_m * kCmPerM},
      {"manual_angle_deg", st.manual_angle_rad * kDegPerRad},
      {"position_cm", st.position_m * kCmPerM},
      {"angle_deg", st.angle_rad * kDegPerRad},
      {"plant", loop_.plant().describe()},
      {"fault",
       {{"latched", st.mode == Mode::kSafe},
        {"reason", st.fault == Fault::kNone
                       ? json(nullptr)
                       : json(kFaultNames[static_cast<std::size_t>(st.fault)])}}},
      {"controllers", {{"tabular", st.has_tabular}, {"network", st.has_network}}},
      {"persistence", persistence},
      {"loop",
       {{"period_s", learn.period_s},
        {"wall_period_s", st.wall_period_s},
        {"realtime", realtime_},
        {"pm_qos",
         {{"held", pm_qos_held_},
          {"cpu_dma_latency_us", pm_qos_held_ ? json(pm_qos_latency_us_) : json(nullptr)},
          {"error", pm_qos_held_ ? json(nullptr) : json(pm_qos_error_)}}},
        {"periods", st.periods},
        {"overruns", st.overruns},
        {"missed_periods", st.missed_periods},
        {"rejected_commands", st.rejected_commands},
        {"telemetry_drops", st.telemetry_drops},
        {"q_updates", st.q_updates},
        {"wakeup_latency_us", latency_json(latency.wakeup)},
        {"compute_time_us", latency_json(latency.compute)}}},
      {"learning",
       {{"active", learning},
        {"session", session},
        {"trial", learning ? json(st.trial + 1) : json(nullptr)},
        {"trials", st.trials},
        {"iteration", st.iteration},
        {"max_iterations", st.max_iterations},
        {"settle_iterations", st.settle_iterations},
        {"settled_trials", st.settled_trials},
        {"ended", ended},
        {"sessions_completed", st.sessions_completed}}},
  };
}

json Supervisor::config() {
  const std::lock_guard<std::mutex> lock(mutex_);
  json values = api::config_to_json(config_.experiment);
  values.update(api::params_to_json(serve_params(), config_.serve));
  values["api.allowed_origins"] = config_.allowed_origins;
  values["api.allowed_hosts"] = config_.allowed_hosts;
  json runtime = json::array();
  for (auto key : kRuntimeKeys) {
    runtime.push_back(key);
  }
  return json{{"preset", config_.preset},
              {"state_dir", config_.state_dir},
              {"values", values},
              {"runtime", runtime}};
}

json Supervisor::patch_config(const json& changes) {
  if (!changes.is_object() || changes.empty()) {
    throw ApiError(400, "invalid_body", "the body must be a non-empty object of key: value");
  }
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    ServeConfig next = config_;
    for (const auto& [key, value] : changes.items()) {
      if (std::find(kRuntimeKeys.begin(), kRuntimeKeys.end(), key) == kRuntimeKeys.end()) {
        const bool known =
            serve_params().find(key) != nullptr || experiment_params().find(key) != nullptr;
        throw ApiError(400, known ? "not_runtime" : "unknown_key",
                       known ? key +
                                   ": fixed while the daemon runs; set it in the config file "
                                   "or with --set and restart"
                             : key + ": no such key (GET /api/v1/config lists them)");
      }
      if (auto error = set_config_key(next, key, value)) {
        throw ApiError(400, "invalid_value", *error);
      }
    }
    if (auto error = validate(next.experiment)) {
      throw ApiError(400, "invalid_value", *error);
    }
    config_ = next;
  }
  return config();
}

// --- learning sessions ---

SessionRequest parse_session_request(const json& request) {
  only_keys(request, {"trials", "max_iterations", "settle_iterations", "seed", "save"});
  SessionRequest r;
  r.trials = static_cast<int>(int_field(request, "trials", 0, 1, 1'000'000));
  r.max_iterations = static_cast<int>(int_field(request, "max_iterations", 0, 1, 10'000'000));
  r.settle_iterations = static_cast<int>(int_field(request, "settle_iterations", 0, 1, 1'000'000));
  r.seed = static_cast<std::uint64_t>(int_field(request, "seed", 0, 1, INT64_MAX));
  if (request.contains("save")) {
    if (!request.at("save").is_boolean()) {
      throw ApiError(400, "invalid_field",
                     "save: expected true or false (false: learn although nothing can be saved)");
    }
    r.save = request.at("save").get<bool>();
  }
  return r;
}

json Supervisor::start_trials(const json& request) {
  return start_session(parse_session_request(request));
}

json Supervisor::start_session(const SessionRequest& request) {
  SessionRecord record;
  Command start;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    const LoopStatus st = loop_.status();
    if (st.mode == Mode::kLearn || (!sessions_.empty() && (sessions_.back().state == "pending" ||
                                                           sessions_.back().state == "running"))) {
      throw ApiError(409, "learning", "a learning session is running; stop it first");
    }
    if (st.mode == Mode::kSafe) {
      throw ApiError(409, "fault_latched",
                     "the loop is in safe; POST /api/v1/fault/reset before learning");
    }
    refuse_unless_plant_ready("learning");
    refuse_when_closing();
    if (!persistence_.writable && request.save) {
      throw ApiError(409, "state_unwritable",
                     "the state directory " + state_dir_.string() + " cannot be written (" +
                         persistence_.last_error +
                         "): what this session learns would be lost at exit; fix the directory, "
                         "or send \"save\": false to learn without saving");
    }
    const auto& learn = config_.experiment.learn;
    record.id = sessions_.empty() ? 1 : sessions_.back().id + 1;
    record.state = "pending";
    record.trials = request.trials > 0 ? request.trials : learn.trials;
    record.max_iterations =
        request.max_iterations > 0 ? request.max_iterations : learn.max_iterations;
    record.settle_iterations =
        request.settle_iterations > 0 ? request.settle_iterations : learn.settle_iterations;
    record.seed = request.seed;
    record.started_at = utc_timestamp();
    record.ordinal = ++sessions_posted_;
    record.completed_before = st.sessions_completed;
    start.kind = Command::Kind::kStartLearning;
    start.count = record.trials;
    start.max_iterations = record.max_iterations;
    start.settle_iterations = record.settle_iterations;
    start.seed = record.seed;
    if (loop_.post(start) == 0) {
      --sessions_posted_;
      throw ApiError(503, "busy", "the control loop's command queue is full; try again");
    }
    trial_rows_.clear();
    sessions_.push_back(record);
  }
  const bool running = wait_for([&](const LoopStatus& st) {
    return static_cast<std::uint64_t>(st.sessions_started) >= record.ordinal;
  });
  const std::lock_guard<std::mutex> lock(mutex_);
  SessionRecord& session = sessions_.back();
  if (!running) {
    session.state = "rejected";
    sessions_posted_ = static_cast<std::uint64_t>(loop_.status().sessions_started);
    write_sessions_locked();
    throw ApiError(409, "rejected", "the control loop did not start the session");
  }
  session.state = "running";
  write_sessions_locked();
  log(kLogInfo, "learning session " + std::to_string(session.id) + ": " +
                    std::to_string(session.trials) + " trials");
  return session_json(session);
}

json Supervisor::stop_trials() {
  if (loop_.status().mode != Mode::kLearn) {
    throw ApiError(409, "not_learning", "no learning session is running");
  }
  Command stop;
  stop.kind = Command::Kind::kStopLearning;
  const auto st = wait_applied(post(stop));
  if (!st) {
    throw ApiError(503, "loop_stalled", "the control loop did not take the stop in time");
  }
  note_stopped(*st);  // Q and the session record are on disk before the answer
  const std::lock_guard<std::mutex> lock(mutex_);
  return sessions_.empty() ? json(nullptr) : session_json(sessions_.back());
}

json Supervisor::trials(std::size_t offset, std::size_t limit) {
  const std::lock_guard<std::mutex> lock(mutex_);
  json sessions = json::array();
  for (const auto& s : sessions_) {
    sessions.push_back(session_json(s));
  }
  json page = json::array();
  for (std::size_t i = offset; i < trials_.size() && i < offset + limit; ++i) {
    const auto& t = trials_[i];
    page.push_back(json{{"id", t.id},
                        {"session", t.session},
                        {"trial", t.trial},
                        {"iterations", t.iterations},
                        {"ended", t.ended},
                        {"return", t.trial_return},
                        {"start_cm", t.start_cm}});
  }
  return json{{"total", trials_.size()},
              {"offset", offset},
              {"limit", limit},
              {"sessions", sessions},
              {"trials", page}};
}

/// The CSV of a trial: its file once ended, the rows so far while it runs.
std::optional<std::string> Supervisor::trial_rows(const std::string& id) {
  if (!valid_trial_id(id)) {
    throw ApiError(404, "not_found", "no trial '" + id + "' (ids look like s0001-t0001)");
  }
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    const LoopStatus st = loop_.status();
    if (!sessions_.empty() && st.mode == Mode::kLearn && st.trial >= 0) {
      std::array<char, 32> name{};
      std::snprintf(name.data(), name.size(), "s%04d-t%04d", sessions_.back().id, st.trial + 1);
      if (id == name.data()) {
        auto it = trial_rows_.find(st.trial);
        return it == trial_rows_.end() ? std::string() : it->second;
      }
    }
  }
  const fs::path file = state_dir_ / "trials" / (id + ".csv");
  std::ifstream in(file);
  if (!in) {
    return std::nullopt;
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

json Supervisor::trial(const std::string& id) {
  const auto csv = trial_rows(id);
  if (!csv) {
    throw ApiError(404, "not_found", "no trial '" + id + "'");
  }
  json summary = json{{"id", id}, {"ended", "running"}};
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& t : trials_) {
      if (t.id == id) {
        summary = json{{"id", t.id},
                       {"session", t.session},
                       {"trial", t.trial},
                       {"iterations", t.iterations},
                       {"ended", t.ended},
                       {"return", t.trial_return},
                       {"start_cm", t.start_cm}};
      }
    }
  }
  const std::array<const char*, 5> columns{"iteration", "t_s", "position_cm", "velocity_cm_s",
                                           "angle_deg"};
  std::array<json, 5> values;
  for (auto& v : values) {
    v = json::array();
  }
  std::istringstream in(*csv);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::stringstream fields(line);
    std::string cell;
    for (std::size_t c = 0; c < columns.size() && std::getline(fields, cell, ','); ++c) {
      if (c == 0) {
        values[c].push_back(std::stoi(cell));
      } else {
        values[c].push_back(std::stod(cell));
      }
    }
  }
  json trajectory = json::object();
  for (std::size_t c = 0; c < columns.size(); ++c) {
    trajectory[columns[c]] = values[c];
  }
  summary["trajectory"] = trajectory;
  return summary;
}

std::string Supervisor::trial_csv(const std::string& id) {
  auto csv = trial_rows(id);
  if (!csv) {
    throw ApiError(404, "not_found", "no trial '" + id + "'");
  }
  return *csv;
}

// --- Q, policy, network ---

json Supervisor::q() {
  auto [q, visits, version] = q_snapshot();
  json out = api::q_table_to_json(q, visits);
  const LearningSpace& space = loop_.space();
  const auto& learn = loop_.config().learn;
  json edges = json::array();
  const Grid1D& position = space.grid().dim(0);
  for (int i = 0; i <= position.levels(); ++i) {
    edges.push_back(position.edge(i) * kCmPerM);
  }
  json angles = json::array();
  for (int a = 0; a < space.actions(); ++a) {
    angles.push_back(space.action_rad(a) * kDegPerRad);
  }
  out["state_edges_cm"] = edges;
  out["action_angles_deg"] = angles;
  out["position_levels"] = learn.position_levels;
  out["velocity_levels"] = learn.velocity_levels;
  if (space.uses_velocity()) {
    json velocity_edges = json::array();
    const Grid1D& velocity = space.grid().dim(1);
    for (int i = 0; i <= velocity.levels(); ++i) {
      velocity_edges.push_back(velocity.edge(i) * kCmPerM);
    }
    out["velocity_edges_cm_s"] = velocity_edges;
  }
  out["version"] = version;
  return out;
}

json Supervisor::put_q(const json& table) {
  refuse_while_learning("replacing Q");
  auto q = std::make_unique<Eigen::MatrixXd>();
  auto visits = std::make_unique<Eigen::MatrixXi>();
  if (auto error = api::q_table_from_json(table, loop_.space().states(), loop_.space().actions(),
                                          *q, *visits)) {
    throw ApiError(400, "invalid_q", *error);
  }
  const Eigen::MatrixXd q_copy = *q;
  const Eigen::MatrixXi visits_copy = *visits;
  const std::uint64_t version = q_snapshot().version;
  Command replace;
  replace.kind = Command::Kind::kReplaceQ;
  replace.q = q.get();
  replace.visits = visits.get();
  post(replace);
  (void)q.release();  // the loop's now; it comes back on the retire ring
  (void)visits.release();
  (void)wait_for_q_after(version);
  install_tabular(loop_, extract_policy(loop_.space(), q_copy, visits_copy));
  persist_q(q_copy, visits_copy);
  return json{{"states", q_copy.rows()}, {"actions", q_copy.cols()}, {"replaced", true}};
}

json Supervisor::delete_q() {
  refuse_while_learning("resetting Q");
  auto [q, visits, version] = q_snapshot();
  Command reset;
  reset.kind = Command::Kind::kResetQ;
  post(reset);
  if (auto after = wait_for_q_after(version)) {
    q = std::move(after->q);
    visits = std::move(after->visits);
  }
  persist_q(q, visits);
  return json{{"states", q.rows()}, {"actions", q.cols()}, {"reset", true}};
}

json Supervisor::policy() {
  auto [q, visits, version] = q_snapshot();
  const LearningSpace& space = loop_.space();
  const TabularPolicy policy = extract_policy(space, q, visits);
  json states = json::array();
  const Grid1D& position = space.grid().dim(0);
  for (int s = 0; s < space.states(); ++s) {
    const int level = space.grid().level(s, 0);
    json entry{
        {"state", s},
        {"position_cm", {position.edge(level) * kCmPerM, position.edge(level + 1) * kCmPerM}},
        {"action", policy.action[static_cast<std::size_t>(s)] >= 0
                       ? json(policy.action[static_cast<std::size_t>(s)])
                       : json(nullptr)},
        {"angle_deg", policy.action[static_cast<std::size_t>(s)] >= 0
                          ? json(policy.angle_rad[static_cast<std::size_t>(s)] * kDegPerRad)
                          : json(nullptr)},
        {"visits", visits.row(s).sum()}};
    if (space.uses_velocity()) {
      const Grid1D& velocity = space.grid().dim(1);
      const int v = space.grid().level(s, 1);
      entry["velocity_cm_s"] = {velocity.edge(v) * kCmPerM, velocity.edge(v + 1) * kCmPerM};
    }
    states.push_back(entry);
  }
  json curve = nullptr;
  std::optional<Mlp> net;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    net = network_;
  }
  if (net) {
    NetworkController controller(*net, loop_.config().learn.action_limit_rad);
    json x = json::array();
    json angle = json::array();
    const double length_m = loop_.config().plant.beam_length_m;
    constexpr int kPoints = 81;
    for (int i = 0; i < kPoints; ++i) {
      const double p = length_m * i / (kPoints - 1);
      x.push_back(p * kCmPerM);
      angle.push_back(controller.update(Observation{0.0, p, 0.0}, 0.0) * kDegPerRad);
    }
    curve = json{{"position_cm", x}, {"angle_deg", angle}, {"velocity_cm_s", 0.0}};
  }
  return json{{"states", states}, {"network", curve}, {"q_version", version}};
}

json Supervisor::train_network() {
  auto [q, visits, version] = q_snapshot();
  if (!(visits.array() > 0).any()) {
    throw ApiError(409, "nothing_learned", "Q has no visited state to fit a network to");
  }
  Mlp fitted;
  const FitReport report = install_learned(loop_, q, visits, fitted);
  std::string document = api::network_to_json(fitted).dump();
  persist_network(document);
  set_network(fitted, std::move(document));
  wait_for([](const LoopStatus& st) { return st.has_network; });
  return json{{"rmse_deg", report.rmse * kDegPerRad},
              {"max_error_deg", report.max_abs_error * kDegPerRad},
              {"iterations", report.iterations},
              {"hidden", fitted.hidden()},
              {"inputs", fitted.inputs()}};
}

json Supervisor::network() {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (network_document_.empty()) {
    throw ApiError(404, "no_network",
                   "no network yet: learn, POST /api/v1/network/train or PUT one");
  }
  return json::parse(network_document_);
}

json Supervisor::put_network(const json& document) {
  std::string error;
  const auto net = api::network_from_json(document, loop_.space().grid().dims(), error);
  if (!net) {
    throw ApiError(400, "invalid_network", error);
  }
  install_network(loop_, *net);
  std::string text = document.dump();
  persist_network(text);
  set_network(*net, std::move(text));
  wait_for([](const LoopStatus& st) { return st.has_network; });
  return json{{"installed", true}, {"hidden", net->hidden()}, {"inputs", net->inputs()}};
}

// --- evaluation ---

json Supervisor::evaluate(const json& request) {
  only_keys(request, {"start_cm"});
  ExperimentConfig config = loop_.config();
  if (request.contains("start_cm")) {
    config.eval.start_m =
        number_field(request, "start_cm", 0.0, config.plant.beam_length_m * kCmPerM) / kCmPerM;
  }
  const LearningSpace& space = loop_.space();
  auto [q, visits, version] = q_snapshot();
  std::optional<Mlp> net;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    net = network_;
  }
  // The same runs as the offline experiment: a fresh rig per controller, one start, one noise
  // stream (Fig. 9, Table 3).
  std::vector<ControllerEvaluation> runs;
  if ((visits.array() > 0).any()) {
    TabularController tabular(space, extract_policy(space, q, visits));
    runs.push_back(evaluate_controller(config, space, tabular, "tabular"));
  }
  if (net) {
    NetworkController network(*net, config.learn.action_limit_rad);
    runs.push_back(evaluate_controller(config, space, network, "network"));
  }
  PidController pid(config.pid, config.learn.setpoint_m, config.plant.angle_limit_rad);
  runs.push_back(evaluate_controller(config, space, pid, "pid"));
  LqrController lqr(config.lqr, config.plant, config.learn.period_s, config.learn.setpoint_m,
                    config.plant.angle_limit_rad);
  runs.push_back(evaluate_controller(config, space, lqr, "lqr"));
  json controllers = json::array();
  for (const auto& run : runs) {
    json t = json::array();
    json x = json::array();
    json a = json::array();
    for (const auto& p : run.response) {
      t.push_back(p.time_s);
      x.push_back(p.position_m * kCmPerM);
      a.push_back(p.angle_rad * kDegPerRad);
    }
    controllers.push_back(json{{"name", run.name},
                               {"goal_band", api::metrics_to_json(run.goal_band)},
                               {"tight_band", api::metrics_to_json(run.tight_band)},
                               {"response", {{"t_s", t}, {"position_cm", x}, {"angle_deg", a}}}});
  }
  return json{{"start_cm", config.eval.start_m * kCmPerM},
              {"setpoint_cm", config.learn.setpoint_m * kCmPerM},
              {"goal_band_cm", {space.goal_lo_m() * kCmPerM, space.goal_hi_m() * kCmPerM}},
              {"controllers", controllers}};
}

// --- modes ---

json Supervisor::set_mode(const json& request) {
  only_keys(request, {"mode", "setpoint_cm", "angle_deg"});
  if (!request.contains("mode") || !request.at("mode").is_string()) {
    throw ApiError(400, "invalid_field",
                   "mode: required, one of idle, learn, tabular, network, "
                   "pid, lqr, manual, safe");
  }
  const std::string name = request.at("mode").get<std::string>();
  const auto* const it = std::find(kModeNames.begin(), kModeNames.end(), name);
  if (it == kModeNames.end()) {
    throw ApiError(400, "invalid_field",
                   "mode: '" + name +
                       "' is not one of idle, learn, tabular, network, pid, "
                       "lqr, manual, safe");
  }
  const auto mode = static_cast<Mode>(it - kModeNames.begin());
  const auto& config = loop_.config();
  if (request.contains("setpoint_cm") && mode != Mode::kPid && mode != Mode::kLqr) {
    throw ApiError(400, "invalid_field",
                   "setpoint_cm: only for pid and lqr; the learned controllers hold the setpoint "
                   "they learned (learn.setpoint_cm)");
  }
  if (request.contains("angle_deg") && mode != Mode::kManual) {
    throw ApiError(400, "invalid_field", "angle_deg: only for manual");
  }
  if (mode == Mode::kSafe) {
    return estop();
  }
  if (mode == Mode::kLearn) {
    return json{{"mode", "learn"}, {"session", start_session(SessionRequest{})}};
  }
  const LoopStatus st = loop_.status();
  if (st.mode == Mode::kSafe) {
    throw ApiError(409, "fault_latched", "the loop is in safe; POST /api/v1/fault/reset first");
  }
  if (mode != Mode::kIdle && mode != Mode::kSafe) {
    refuse_unless_plant_ready(("mode " + name).c_str());
  }
  if (mode == Mode::kTabular && !st.has_tabular) {
    throw ApiError(409, "no_policy", "no tabular policy yet: learn or PUT /api/v1/q first");
  }
  if (mode == Mode::kNetwork && !st.has_network) {
    throw ApiError(409, "no_network", "no network yet: learn, train or PUT /api/v1/network first");
  }
  json out{{"mode", name}};
  // Values before the mode, so that the mode's first period already uses them; the answer waits
  // until the loop has applied all of them (its ticket), not only until the mode reads right.
  if (request.contains("setpoint_cm")) {
    const double cm =
        number_field(request, "setpoint_cm", 0.0, config.plant.beam_length_m * kCmPerM);
    Command setpoint;
    setpoint.kind = Command::Kind::kSetSetpoint;
    setpoint.value = cm / kCmPerM;
    post(setpoint);
    out["setpoint_cm"] = cm;
  }
  if (request.contains("angle_deg")) {
    const double limit_deg = config.plant.angle_limit_rad * kDegPerRad;
    const double deg = number_field(request, "angle_deg", -limit_deg, limit_deg);
    Command angle;
    angle.kind = Command::Kind::kSetManualAngle;
    angle.value = deg / kDegPerRad;
    post(angle);
    out["angle_deg"] = deg;
  }
  Command command;
  command.kind = Command::Kind::kSetMode;
  command.mode = mode;
  const auto applied = wait_applied(post(command));
  if (!applied || applied->mode != mode) {
    throw ApiError(409, "rejected", "the control loop did not switch to " + name);
  }
  note_stopped(*applied);
  return out;
}

json Supervisor::estop() {
  Command command;
  command.kind = Command::Kind::kEstop;
  const auto st = wait_applied(post(command));
  if (!st) {
    // Queued all the same: the loop levels the beam when it next runs.
    throw ApiError(503, "loop_stalled", "the control loop did not take the e-stop in time");
  }
  note_stopped(*st);
  const Fault fault = st->fault;
  return json{{"mode", mode_name(st->mode)},
              {"fault", kFaultNames[static_cast<std::size_t>(fault)]}};
}

json Supervisor::reset_fault() {
  if (loop_.status().mode != Mode::kSafe) {
    throw ApiError(409, "no_fault", "no fault is latched");
  }
  const json plant = loop_.plant().describe();
  if (plant.contains("link") && plant.at("link") != "up") {
    throw ApiError(409, "plant_fault",
                   "the rig's link is " + plant.at("link").get<std::string>() +
                       "; the fault can be reset once it is up again");
  }
  Command command;
  command.kind = Command::Kind::kResetFault;
  const auto st = wait_applied(post(command));
  if (!st || st->mode == Mode::kSafe) {
    throw ApiError(409, "plant_fault", "the plant's fault persists; the loop stays in safe");
  }
  return json{{"mode", mode_name(st->mode)}, {"fault", nullptr}};
}

// --- telemetry and metrics ---

namespace {

std::string sample_json(const TelemetrySample& s) {
  std::array<char, 320> text{};
  const int n = std::snprintf(
      text.data(), text.size(),
      "{\"seq\":%llu,\"t_s\":%.4f,\"position_cm\":%.3f,\"velocity_cm_s\":%.3f,"
      "\"angle_deg\":%.3f,\"setpoint_cm\":%.3f,\"mode\":\"%s\",\"trial\":%d,\"iteration\":%d}",
      static_cast<unsigned long long>(s.sequence), s.time_s, s.position_m * kCmPerM,  // NOLINT
      s.velocity_m_s * kCmPerM, s.angle_rad * kDegPerRad, s.setpoint_m * kCmPerM, mode_name(s.mode),
      s.trial >= 0 ? s.trial + 1 : 0, s.iteration);
  return {text.data(), static_cast<std::size_t>(std::max(n, 0))};
}

}  // namespace

std::vector<api::TelemetryEvent> Supervisor::telemetry(std::optional<std::uint64_t> after,
                                                       std::size_t limit,
                                                       std::chrono::milliseconds wait) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (after && wait.count() > 0) {
    telemetry_cv_.wait_for(lock, wait, [&] {
      return shutting_down_ || (!history_.empty() && newest_sequence_ > *after);
    });
  }
  auto first = history_.begin();
  if (after) {
    first = std::upper_bound(
        history_.begin(), history_.end(), *after,
        [](std::uint64_t seq, const TelemetrySample& s) { return seq < s.sequence; });
  } else if (history_.size() > limit) {
    first = history_.end() - static_cast<std::ptrdiff_t>(limit);
  }
  std::vector<TelemetrySample> picked;
  for (auto it = first; it != history_.end() && picked.size() < limit; ++it) {
    picked.push_back(*it);
  }
  lock.unlock();
  std::vector<api::TelemetryEvent> out;
  out.reserve(picked.size());
  for (const auto& s : picked) {
    out.push_back(api::TelemetryEvent{s.sequence, sample_json(s)});
  }
  return out;
}

std::uint64_t Supervisor::newest_sequence() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return newest_sequence_;
}

void Supervisor::write_metrics(api::MetricsWriter& out) {
  const LoopStatus st = loop_.status();
  const LoopLatency latency = loop_.latency();
  constexpr std::array<double, 10> kBoundsUs{1, 2, 5, 10, 20, 50, 100, 200, 500, 1000};
  auto histogram = [&](const char* name, const char* help,
                       const rt::LatencyHistogram<kHistogramBuckets>& h) {
    std::array<double, kBoundsUs.size()> bounds_s{};
    std::array<std::uint64_t, kBoundsUs.size()> cumulative{};
    std::size_t used = 0;
    std::uint64_t seen = 0;
    std::size_t bucket = 0;
    for (const double bound_us : kBoundsUs) {
      // Bucket b holds [b, b + 1) µs: below `bound_us` are buckets 0 … bound_us − 1.
      while (bucket < static_cast<std::size_t>(bound_us) && bucket < kHistogramBuckets) {
        seen += h.counts[bucket++];
      }
      bounds_s[used] = bound_us / 1e6;
      cumulative[used++] = seen;
    }
    out.histogram(name, help, std::span(bounds_s.data(), used), std::span(cumulative.data(), used),
                  h.samples, static_cast<double>(h.sum_ns) / 1e9);
  };
  histogram("qbeam_loop_wakeup_latency_seconds",
            "Control loop: from the period's deadline to the thread running.", latency.wakeup);
  histogram("qbeam_loop_compute_seconds", "Control loop: one period's work, from wake-up to done.",
            latency.compute);
  out.counter("qbeam_loop_periods_total", "Control periods run.", static_cast<double>(st.periods));
  out.counter("qbeam_loop_overruns_total", "Periods whose work ended after the next deadline.",
              static_cast<double>(st.overruns));
  out.counter("qbeam_loop_missed_periods_total", "Periods skipped to catch up after an overrun.",
              static_cast<double>(st.missed_periods));
  out.counter("qbeam_loop_rejected_commands_total", "Commands the loop refused or could not queue.",
              static_cast<double>(st.rejected_commands));
  out.counter("qbeam_telemetry_drops_total",
              "Telemetry samples lost because housekeeping fell behind.",
              static_cast<double>(st.telemetry_drops));
  const json plant = loop_.plant().describe();
  auto plant_number = [&plant](const char* key) {
    return plant.contains(key) && plant.at(key).is_number() ? plant.at(key).get<double>() : 0.0;
  };
  out.counter("qbeam_serial_errors_total",
              "Serial read/write failures and hang-ups (0 on the simulated plant).",
              plant_number("serial_errors"));
  out.counter("qbeam_serial_decode_errors_total",
              "Firmata bytes dropped: cut messages, stray bytes, oversized sysex.",
              plant_number("decode_errors"));
  out.counter("qbeam_serial_connects_total", "Completed Firmata handshakes.",
              plant_number("connects"));
  out.counter("qbeam_plant_samples_total", "Sensor reports received from the rig.",
              plant_number("samples"));
  out.gauge("qbeam_plant_link_up", "1 while the rig's link is up (always 1 on the simulation).",
            !plant.contains("link") || plant.at("link") == "up" ? 1.0 : 0.0);
  out.gauge("qbeam_plant_sample_age_seconds", "Age of the newest sensor report (the rig).",
            plant_number("sample_age_ms") / 1000.0);
  out.family("qbeam_trials_total", "counter", "Learning trials ended, by how they ended.");
  out.sample("qbeam_trials_total", "ended=\"settled\"",
             static_cast<double>(st.trials_settled_total));
  out.sample("qbeam_trials_total", "ended=\"max_iterations\"",
             static_cast<double>(st.trials_max_iterations_total));
  out.counter("qbeam_q_updates_total", "Q-table updates (eq. 8) since start.",
              static_cast<double>(st.q_updates));
  out.counter("qbeam_learning_sessions_total", "Learning sessions started.",
              static_cast<double>(st.sessions_started));
  out.family("qbeam_mode", "gauge", "The loop's mode: 1 for the current one.");
  for (std::size_t m = 0; m < kModeNames.size(); ++m) {
    out.sample("qbeam_mode", "mode=\"" + std::string(kModeNames[m]) + "\"",
               static_cast<std::size_t>(st.mode) == m ? 1.0 : 0.0);
  }
  out.gauge("qbeam_fault_latched", "1 while the loop is latched in safe.",
            st.mode == Mode::kSafe ? 1.0 : 0.0);
  out.gauge("qbeam_ball_position_meters", "Measured ball position along the beam.", st.position_m);
  out.gauge("qbeam_beam_angle_radians", "Commanded beam angle.", st.angle_rad);
  out.gauge("qbeam_realtime", "1 when the control thread runs SCHED_FIFO.", realtime_ ? 1.0 : 0.0);
  out.gauge("qbeam_pm_qos_held",
            "1 while the daemon holds its PM QoS request (/dev/cpu_dma_latency).",
            pm_qos_held_ ? 1.0 : 0.0);
  out.gauge("qbeam_cpu_dma_latency_seconds",
            "The CPU wake-up latency bound the daemon's PM QoS request holds (-1 when none).",
            pm_qos_held_ ? pm_qos_latency_us_ / 1e6 : -1.0);
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    out.counter("qbeam_persist_failures_total",
                "Writes to the state directory that failed (Q, network, sessions, trial logs).",
                static_cast<double>(persistence_.failures));
    out.gauge("qbeam_persistence_ok",
              "1 while everything is being saved; 0 while a file's last write failed, trial logs "
              "are paused for space, or the state directory is not writable.",
              persistence_.unsaved.empty() && persistence_.writable ? 1.0 : 0.0);
  }
}

}  // namespace qbeam::daemon
