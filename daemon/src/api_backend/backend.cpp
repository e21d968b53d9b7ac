// The REST API's routes on the supervisor's parts (status: status.cpp; metrics and telemetry:
// metrics.cpp).
#include "api_backend/backend.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <thread>

#include "api_backend/api_errors.hpp"
#include "api_backend/requests.hpp"
#include "common/atomic_file.hpp"
#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "common/trial_id.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/experiment.hpp"
#include "qbeam/core/identification.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

using api::ApiError;
using nlohmann::json;

}  // namespace

void ApiBackend::refuse_when_closing() const {
  if (supervisor_.closing()) {
    throw ApiError(503, "shutting_down", "the daemon is shutting down; the beam is level");
  }
  if (supervisor_.commissioning().handed_over()) {
    throw ApiError(409, "commissioning",
                   "the rig is handed over to a commissioning: the loop does not run until it "
                   "ends (GET /api/v1/commissioning shows it; POST /api/v1/commissioning/stop or "
                   "the e-stop stops it)");
  }
}

std::uint64_t ApiBackend::post(OwnedCommand command) {
  if (!std::holds_alternative<cmd::Estop>(command.get().body)) {
    refuse_when_closing();
  }
  const std::uint64_t ticket = loop_.post(std::move(command));
  if (ticket == 0) {
    throw ApiError(503, "busy", "the control loop's command queue is full; try again");
  }
  return ticket;
}

ApiBackend::QSnapshot ApiBackend::q_snapshot() const {
  QSnapshot out;
  out.version = loop_.read_q(out.q, out.visits);
  return out;
}

std::optional<ApiBackend::QSnapshot> ApiBackend::wait_for_q_after(std::uint64_t version) const {
  QSnapshot out;
  const bool published = loop_.wait_for([&](const LoopStatus&) {
    out.version = version;
    return loop_.try_read_q(out.q, out.visits, out.version) == rt::ReadOutcome::kCopied;
  });
  return published ? std::optional<QSnapshot>(std::move(out)) : std::nullopt;
}

void ApiBackend::refuse_while_learning(const char* what) const {
  if (loop_.status().mode == Mode::kLearn) {
    throw ApiError(409, "learning",
                   std::string(what) +
                       " is refused while a learning session runs; "
                       "POST /api/v1/trials/stop first");
  }
  refuse_while_finishing(what);
}

void ApiBackend::refuse_while_finishing(const char* what) const {
  refuse_when_closing();
  if (supervisor_.sessions().finishing()) {
    throw ApiError(409, "finishing",
                   std::string(what) +
                       " is refused while the learning session that just ended installs what it "
                       "learned (policy, network, gate), which would replace it; try again once "
                       "status.learning.session.state is completed");
  }
}

void ApiBackend::refuse_unless_plant_ready(const std::string& what) const {
  if (const std::string why = plant_not_ready_reason(loop_); !why.empty()) {
    throw ApiError(409, "plant_not_ready", what + " is refused: " + why);
  }
}

void ApiBackend::refuse_while_identifying(const std::string& what) const {
  if (const IdentificationState id = supervisor_.identifications().state();
      id == IdentificationState::kRecording || id == IdentificationState::kFitting) {
    throw ApiError(409, "identifying",
                   what +
                       " is refused while an identification records or fits; POST "
                       "/api/v1/identification/stop ends a recording");
  }
}

json ApiBackend::calibration() {
  const auto [calibration, saved] = supervisor_.calibration().get();
  return json{{"calibration", calibration_to_json(calibration)},
              {"source", saved ? "saved" : "default"},
              {"plant", loop_.plant().name()}};
}

json ApiBackend::put_calibration(const json& document) {
  refuse_when_closing();
  // A rig's fit corrects the calibration its record was taken under.
  refuse_while_identifying("a new calibration");
  const auto& plant = loop_.config().plant;
  Calibration calibration;
  try {
    calibration = calibration_from_json(document, plant.beam_length_m, plant.angle_limit_rad);
  } catch (const std::invalid_argument& e) {
    throw ApiError(400, "invalid_calibration", e.what());
  }
  try {
    supervisor_.calibration().replace(calibration, supervisor_.store().dir() / "calibration.json",
                                      loop_.plant());
  } catch (const std::exception& e) {
    throw ApiError(500, "persist_failed", e.what());
  }
  log(kLogInfo, "calibration replaced through the API");
  return json{{"calibration", calibration_to_json(calibration)},
              {"source", "saved"},
              {"plant", loop_.plant().name()}};
}

// --- status and config ---

json ApiBackend::config() {
  const ServeConfig config = supervisor_.config().get();
  json values = api::config_to_json(config.experiment);
  values.update(api::params_to_json(serve_params(), config.serve));
  values["api.allowed_origins"] = config.allowed_origins;
  values["api.allowed_hosts"] = config.allowed_hosts;
  json runtime = json::array();
  for (auto key : runtime_keys()) {
    runtime.push_back(key);
  }
  return json{{"preset", config.preset},
              {"state_dir", config.state_dir},
              {"values", values},
              {"runtime", runtime}};
}

json ApiBackend::patch_config(const json& changes) {
  refuse_when_closing();
  if (!changes.is_object() || changes.empty()) {
    throw ApiError(400, "invalid_body", "the body must be a non-empty object of key: value");
  }
  supervisor_.config().update([&changes](ServeConfig& next) {
    for (const auto& [key, value] : changes.items()) {
      const auto runtime = runtime_keys();
      if (std::find(runtime.begin(), runtime.end(), key) == runtime.end()) {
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
  });
  return config();
}

// --- learning sessions ---

json ApiBackend::start_trials(const json& request) {
  refuse_when_closing();
  return start_session(parse_session_request(request));
}

json ApiBackend::start_session(const SessionRequest& request) {
  try {
    return session_json(
        supervisor_.sessions().start(request, LearningSessions::Wait::kUntilRunning));
  } catch (const Refused& refused) {
    throw api_error(refused);
  }
}

json ApiBackend::stop_trials() {
  refuse_when_closing();
  if (loop_.status().mode != Mode::kLearn) {
    throw ApiError(409, "not_learning", "no learning session is running");
  }
  const auto st = loop_.wait_applied(post(cmd::StopLearning{}));
  if (!st) {
    throw ApiError(503, "loop_stalled", "the control loop did not take the stop in time");
  }
  supervisor_.sessions().note_stopped(*st);  // Q and the session record are on disk first
  const auto last = supervisor_.session_log().last();
  return last ? session_json(*last) : json(nullptr);
}

json ApiBackend::continue_trial() {
  refuse_when_closing();
  const LoopStatus before = loop_.status();
  if (before.mode != Mode::kLearn) {
    throw ApiError(409, "not_learning", "no learning session is running");
  }
  if (before.placement != PlacementState::kWaiting && before.placement != PlacementState::kPaused) {
    throw ApiError(
        409, "not_waiting",
        "the session is not waiting for the ball (learn.placement " +
            std::string(kPlacementNames[static_cast<std::size_t>(loop_.config().learn.placement)]) +
            (before.placement == PlacementState::kPlacing
                 ? "; the baseline is placing it now)"
                 : "; trial " + std::to_string(before.trial + 1) + " is running)"));
  }
  const auto st = loop_.wait_applied(post(cmd::ContinueTrial{}));
  if (!st) {
    throw ApiError(503, "loop_stalled", "the control loop did not take the request in time");
  }
  return learning_json(*st);
}

json ApiBackend::trials(std::size_t offset, std::size_t limit) {
  json sessions = json::array();
  for (const auto& s : supervisor_.session_log().sessions()) {
    sessions.push_back(session_json(s));
  }
  const auto [records, total] = supervisor_.session_log().trials(offset, limit);
  json page = json::array();
  for (const auto& t : records) {
    page.push_back(trial_json(t));
  }
  return json{{"total", total},
              {"offset", offset},
              {"limit", limit},
              {"sessions", sessions},
              {"trials", page}};
}

/// 404 for a trial without a log: never recorded, or listed but its file deleted by retention.
ApiError ApiBackend::no_trial_log(const std::string& id) const {
  if (supervisor_.session_log().find_trial(id)) {
    return {404, "not_found",
            "trial '" + id +
                "' is listed but its log is gone: older logs are deleted beyond "
                "serve.trial_logs_keep (" +
                std::to_string(supervisor_.fixed().serve.trial_logs_keep) +
                ") or were not written (a full disk)"};
  }
  return {404, "not_found", "no trial '" + id + "'"};
}

/// The CSV of a trial: its file once ended, the rows so far while it runs.
std::optional<std::string> ApiBackend::trial_rows(const std::string& id) const {
  if (!valid_trial_id(id)) {
    throw ApiError(404, "not_found", "no trial '" + id + "' (ids look like s0001-t0001)");
  }
  const LoopStatus st = loop_.status();
  return supervisor_.session_log().csv(id, st.mode == Mode::kLearn ? st.trial : -1);
}

json ApiBackend::trial(const std::string& id) {
  const auto csv = trial_rows(id);
  if (!csv) {
    throw no_trial_log(id);
  }
  const auto record = supervisor_.session_log().find_trial(id);
  json summary = record ? trial_json(*record) : json{{"id", id}, {"ended", "running"}};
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

std::string ApiBackend::trial_csv(const std::string& id) {
  auto csv = trial_rows(id);
  if (!csv) {
    throw no_trial_log(id);
  }
  return *csv;
}

// --- Q, policy, network ---

json ApiBackend::q() {
  auto [q, visits, version] = q_snapshot();
  json out = api::q_document_to_json(loop_.space(), loop_.config().learn, q, visits);
  out["version"] = version;
  return out;
}

api::Backend::SharedBody ApiBackend::q_body() {
  return q_cache_.get({loop_.q_version(), 0}, monotonic_ns(), [this] { return q().dump(); });
}

json ApiBackend::put_q(const json& table) {
  refuse_while_learning("replacing Q");
  auto q = std::make_unique<Eigen::MatrixXd>();
  auto visits = std::make_unique<Eigen::MatrixXi>();
  if (auto error = api::q_table_from_json(table, loop_.space().states(), loop_.space().actions(),
                                          *q, *visits)) {
    throw ApiError(400, "invalid_q", *error);
  }
  if (auto error = api::q_grid_mismatch(table, loop_.space(), loop_.config().learn)) {
    if (error->starts_with("action_angles_deg")) {
      // The usual cause on a rig: a calibration that lowered the angle limit.
      const std::string limit = shortest(loop_.config().plant.angle_limit_rad * kDegPerRad);
      *error += "; this daemon's actions span its angle limit, ±" + limit +
                " deg (plant.angle_limit_deg, or the rig's calibration.json servo.beam_limit_deg "
                "if smaller): learn on the rig's profile (qbeamd identify writes the limit into "
                "it) or with --set plant.angle_limit_deg=" +
                limit;
    }
    throw ApiError(400, "invalid_q", *error);
  }
  const Eigen::MatrixXd q_copy = *q;
  const Eigen::MatrixXi visits_copy = *visits;
  const std::uint64_t version = q_snapshot().version;
  post(cmd::ReplaceQ{q.release(), visits.release()});  // the loop's now; they come back retired
  (void)wait_for_q_after(version);
  TabularPolicy policy = extract_policy(loop_.space(), q_copy, visits_copy);
  const json gate =
      gate_replaced(Mode::kTabular, [&] { return gate_tabular(loop_.config(), policy, "PUT /q"); });
  install_tabular(loop_, std::move(policy));
  supervisor_.store().save_q(q_copy, visits_copy);
  return json{
      {"states", q_copy.rows()}, {"actions", q_copy.cols()}, {"replaced", true}, {"gate", gate}};
}

json ApiBackend::gate_replaced(Mode driving, const std::function<GateTest()>& test) {
  const auto [gate, fallback] = supervisor_.config().read([](const ServeConfig& c) {
    return std::pair{c.serve.gate, c.serve.gate_fallback};
  });
  if (!gate) {
    supervisor_.sessions().forget_gate(mode_name(driving));
    return nullptr;
  }
  GateTest verdict = test();
  json out = gate_test_json(verdict);
  if (!verdict.passed && loop_.status().mode == driving) {
    // The loop takes the fallback before the new controller: the failed one never drives.
    if (!loop_.wait_applied(post(cmd::SetMode{fallback}))) {
      throw ApiError(503, "loop_stalled", "the control loop did not take the fallback in time");
    }
    log(kLogWarning, "gate: " + verdict.summary() + "; " + std::string(mode_name(fallback)) +
                         " holds the ball instead");
    out["fallback"] = mode_name(fallback);
  } else {
    log(verdict.passed ? kLogInfo : kLogWarning, "gate: " + verdict.summary());
  }
  supervisor_.sessions().record_gate(std::move(verdict));
  return out;
}

json ApiBackend::delete_q() {
  refuse_while_learning("resetting Q");
  // Its ticket, not Q's next version: the status that drops the tabular policy is published at
  // the end of the same period.
  const auto applied = loop_.wait_applied(post(cmd::ResetQ{}));
  if (!applied) {
    throw ApiError(503, "loop_stalled", "the control loop did not take the reset in time");
  }
  if (applied->mode == Mode::kLearn) {
    throw ApiError(409, "learning", "a learning session started before the reset; nothing reset");
  }
  supervisor_.sessions().forget_gate("tabular");
  const auto [q, visits, version] = q_snapshot();
  supervisor_.store().save_q(q, visits);
  return json{{"states", q.rows()}, {"actions", q.cols()}, {"reset", true}};
}

json ApiBackend::policy() {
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
  const std::optional<Mlp> net = supervisor_.network().network();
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

json ApiBackend::train_network() {
  refuse_while_finishing("training the network");
  auto [q, visits, version] = q_snapshot();
  if (!(visits.array() > 0).any()) {
    throw ApiError(409, "nothing_learned", "Q has no visited state to fit a network to");
  }
  const PolicyNetwork learned = install_learned(loop_, q, visits);
  const Mlp& fitted = learned.network;
  const FitReport& report = learned.fit;
  std::string document = api::network_to_json(fitted).dump();
  supervisor_.store().save_network(document);
  supervisor_.network().set(fitted, std::move(document));
  const json gate = gate_replaced(
      Mode::kNetwork, [&] { return gate_network(loop_.config(), fitted, "POST /network/train"); });
  loop_.wait_for([](const LoopStatus& st) { return st.has_network; });
  return json{{"rmse_deg", report.rmse * kDegPerRad},
              {"max_error_deg", report.max_abs_error * kDegPerRad},
              {"iterations", report.iterations},
              {"hidden", fitted.hidden()},
              {"inputs", fitted.inputs()},
              {"refine", api::refine_to_json(learned.refine)},
              {"gate", gate}};
}

json ApiBackend::network() {
  const std::string document = supervisor_.network().document();
  if (document.empty()) {
    throw ApiError(404, "no_network",
                   "no network yet: learn, POST /api/v1/network/train or PUT one");
  }
  return json::parse(document);
}

json ApiBackend::put_network(const json& document) {
  refuse_while_finishing("replacing the network");
  std::string error;
  const auto net = api::network_from_json(document, network_input_count(loop_.config()), error);
  if (!net) {
    throw ApiError(400, "invalid_network", error);
  }
  const json gate = gate_replaced(
      Mode::kNetwork, [&] { return gate_network(loop_.config(), *net, "PUT /network"); });
  install_network(loop_, *net);
  std::string text = document.dump();
  supervisor_.store().save_network(text);
  supervisor_.network().set(*net, std::move(text));
  loop_.wait_for([](const LoopStatus& st) { return st.has_network; });
  return json{
      {"installed", true}, {"hidden", net->hidden()}, {"inputs", net->inputs()}, {"gate", gate}};
}

// --- evaluation ---

json ApiBackend::evaluate(const json& request) {
  only_keys(request, {"start_cm"});
  ExperimentConfig config = loop_.config();
  if (request.contains("start_cm")) {
    config.eval.start_m =
        number_field(request, "start_cm", 0.0, config.plant.beam_length_m * kCmPerM) / kCmPerM;
  }
  const LearningSpace& space = loop_.space();
  auto [q, visits, version] = q_snapshot();
  const std::optional<Mlp> net = supervisor_.network().network();
  // The same runs as the offline experiment: a fresh rig per controller, one start, one noise
  // stream (Fig. 9, Table 3).
  std::vector<ControllerEvaluation> runs;
  if ((visits.array() > 0).any()) {
    TabularController tabular(space, extract_policy(space, q, visits));
    runs.push_back(evaluate_controller(config, space, tabular, "tabular"));
  }
  if (net) {
    NetworkController network = make_network_controller(config, *net);
    runs.push_back(evaluate_controller(config, space, network, "network"));
  }
  PidController pid = make_pid(config);
  runs.push_back(evaluate_controller(config, space, pid, "pid"));
  LqrController lqr = make_lqr(config);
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
                               {"ball_band", api::metrics_to_json(run.ball_band)},
                               {"reached_end_stop", run.reached_end_stop},
                               {"response", {{"t_s", t}, {"position_cm", x}, {"angle_deg", a}}}});
  }
  return json{{"start_cm", config.eval.start_m * kCmPerM},
              {"setpoint_cm", config.learn.setpoint_m * kCmPerM},
              {"goal_band_cm", {space.goal_lo_m() * kCmPerM, space.goal_hi_m() * kCmPerM}},
              {"controllers", controllers}};
}

// --- identification ---

json ApiBackend::start_identification(const json& request) {
  only_keys(request, {"duration_s", "period_s", "amplitude_deg", "seed"});
  refuse_when_closing();
  IdentificationRequest r;
  if (request.contains("duration_s")) {
    r.duration_s = number_field(request, "duration_s", kShortestRecordS, kLongestRecordS);
  }
  if (request.contains("period_s")) {
    r.period_s = number_field(request, "period_s", 0.005, 0.5);
  }
  if (request.contains("amplitude_deg")) {
    const double limit_deg = loop_.config().plant.angle_limit_rad * kDegPerRad;
    r.amplitude_rad = number_field(request, "amplitude_deg", 0.5, limit_deg) * kRadPerDeg;
  }
  r.seed = static_cast<std::uint64_t>(int_field(request, "seed", 0, 1, INT64_MAX));
  try {
    supervisor_.identifications().start(r);
  } catch (const Refused& refused) {
    throw api_error(refused);
  }
  changed();
  return identification();
}

json ApiBackend::identification() { return supervisor_.identifications().describe(); }

json ApiBackend::stop_identification() {
  try {
    supervisor_.identifications().stop();
  } catch (const Refused& refused) {
    throw api_error(refused);
  }
  changed();
  // The loop has ended it; housekeeping records how within a tick.
  for (int i = 0;
       i < 200 && supervisor_.identifications().state() == IdentificationState::kRecording; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return identification();
}

json ApiBackend::identification_profile() {
  auto profile = supervisor_.identifications().profile();
  if (!profile) {
    throw ApiError(404, "not_found",
                   "no identification has completed yet: POST /api/v1/identification first");
  }
  return *profile;
}

// --- commissioning ---

json ApiBackend::start_commissioning(const json& request) {
  const CommissionRequest r = parse_commission_request(request);
  refuse_when_closing();
  if (loop_.status().mode == Mode::kLearn) {
    if (!r.stop_learning) {
      throw ApiError(409, "learning",
                     "commissioning is refused while a learning session runs; send "
                     "\"stop_learning\": true to end it first (what it learned so far is saved), "
                     "or POST /api/v1/trials/stop");
    }
    (void)stop_trials();  // the commissioning learns on the rig's own model
  }
  refuse_while_learning("commissioning");
  refuse_while_identifying("commissioning");
  try {
    supervisor_.commissioning().request(r);
  } catch (const Refused& refused) {
    throw api_error(refused);
  }
  log(kLogInfo, "commissioning asked for: the rig is handed over to qbeamd commission");
  changed();
  return commissioning();
}

json ApiBackend::commissioning() { return supervisor_.commissioning().describe(); }

json ApiBackend::stop_commissioning() {
  try {
    supervisor_.commissioning().ask_stop("POST /api/v1/commissioning/stop");
  } catch (const Refused& refused) {
    throw api_error(refused);
  }
  wait_until_handed_back();
  changed();
  return commissioning();
}

void ApiBackend::wait_until_handed_back() const {
  // The command levels the beam as it stops (its rig daemon's shutdown, or the excitation's).
  for (int i = 0; i < 600 && supervisor_.commissioning().under_way(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

// --- modes ---

json ApiBackend::set_mode(const json& request_body) {
  const ModeRequest request = parse_mode_request(request_body, loop_.config().plant);
  const Mode mode = request.mode;
  const std::string name(mode_name(mode));
  if (mode == Mode::kSafe) {
    return estop(Fault::kModeSafe);
  }
  refuse_when_closing();
  if (mode == Mode::kLearn) {
    return json{{"mode", "learn"}, {"session", start_session(SessionRequest{})}};
  }
  const LoopStatus st = loop_.status();
  if (st.mode == Mode::kSafe) {
    throw ApiError(409, "fault_latched", "the loop is in safe; POST /api/v1/fault/reset first");
  }
  if (st.mode == Mode::kLearn && !request.stop_learning) {
    // A mode ends the session it interrupts: only when the request says so (an e-stop always
    // may; see above).
    throw ApiError(409, "learning",
                   "mode " + name + " would end the running learning session (trial " +
                       std::to_string(st.trial + 1) + " of " + std::to_string(st.trials) +
                       "); send \"stop_learning\": true to end it, or POST /api/v1/trials/stop "
                       "first");
  }
  if (mode != Mode::kIdle) {
    refuse_unless_plant_ready("mode " + name);
  }
  if (mode == Mode::kTabular && !st.has_tabular) {
    throw ApiError(409, "no_policy", "no tabular policy yet: learn or PUT /api/v1/q first");
  }
  if (mode == Mode::kNetwork && !st.has_network) {
    throw ApiError(409, "no_network", "no network yet: learn, train or PUT /api/v1/network first");
  }
  if (const auto gate = supervisor_.sessions().gate()) {
    const GateTest* test = gate->test_of(mode);
    if (test != nullptr && !test->passed && !request.accept_failed_gate) {
      throw ApiError(409, "gate_failed",
                     "the " + name + " controller (from " + test->source +
                         ") failed the gate (settled from " + std::to_string(test->settled) +
                         " of " + std::to_string(test->starts) +
                         " starts on the plant model); send \"accept_failed_gate\": true to "
                         "drive with it anyway");
    }
  }
  json out{{"mode", name}};
  // Values before the mode, so that the mode's first period already uses them; the answer waits
  // until the loop has applied all of them (its ticket), not only until the mode reads right.
  if (request.setpoint_cm) {
    post(cmd::SetSetpoint{*request.setpoint_cm / kCmPerM});
    out["setpoint_cm"] = *request.setpoint_cm;
  }
  if (request.angle_deg) {
    post(cmd::SetManualAngle{*request.angle_deg / kDegPerRad});
    out["angle_deg"] = *request.angle_deg;
  }
  // Through the sessions: a session's end, which may still be choosing its controller, never
  // overrides what was asked here.
  const auto applied = loop_.wait_applied(
      supervisor_.sessions().post_asked_mode(mode, [&] { return post(cmd::SetMode{mode}); }));
  if (!applied || applied->mode != mode) {
    throw ApiError(409, "rejected", "the control loop did not switch to " + name);
  }
  supervisor_.sessions().note_stopped(*applied);
  return out;
}

json ApiBackend::estop(Fault reason) {
  if (supervisor_.commissioning().handed_over()) {
    // The loop does not run: the commissioning holds the rig, and stopping it levels the beam.
    try {
      supervisor_.commissioning().ask_stop(reason == Fault::kEstop ? "the e-stop" : "mode safe");
    } catch (const Refused&) {
      // It ended meanwhile: the daemon is taking the rig back, beam level.
    }
    wait_until_handed_back();
    return json{{"mode", "idle"}, {"fault", nullptr}};
  }
  const auto st = loop_.wait_applied(post(cmd::Estop{reason}));
  if (!st) {
    // Queued all the same: the loop levels the beam when it next runs.
    throw ApiError(503, "loop_stalled", "the control loop did not take the e-stop in time");
  }
  supervisor_.sessions().note_stopped(*st);
  const Fault fault = st->fault;
  return json{{"mode", mode_name(st->mode)},
              {"fault", kFaultNames[static_cast<std::size_t>(fault)]}};
}

json ApiBackend::reset_fault() {
  refuse_when_closing();
  if (loop_.status().mode != Mode::kSafe) {
    throw ApiError(409, "no_fault", "no fault is latched");
  }
  if (const PlantHealth health = loop_.plant().health(); health.link != LinkState::kUp) {
    throw ApiError(409, "plant_fault",
                   "the rig's link is " +
                       std::string(kLinkStateNames[static_cast<std::size_t>(health.link)]) +
                       "; the fault can be reset once it is up again");
  }
  const auto st = loop_.wait_applied(post(cmd::ResetFault{}));
  if (!st || st->mode == Mode::kSafe) {
    throw ApiError(409, "plant_fault", "the plant's fault persists; the loop stays in safe");
  }
  return json{{"mode", mode_name(st->mode)}, {"fault", nullptr}};
}

}  // namespace qbeam::daemon
