#include "supervisor/identifications.hpp"

#include <fstream>
#include <stdexcept>

#include "common/clock.hpp"
#include "common/error.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "report/identification_files.hpp"
#include "supervisor/learning_sessions.hpp"

namespace qbeam::daemon {

using nlohmann::json;

Identifications::Identifications(LoopHandle& loop, RuntimeConfig& config,
                                 CalibrationState& calibration, std::filesystem::path state_dir,
                                 const std::atomic<bool>& closing)
    : loop_(loop),
      config_(config),
      calibration_(calibration),
      state_dir_(std::move(state_dir)),
      closing_(closing) {
  // The newest result survives a restart; one that does not parse is left where it is and
  // reported, never overwritten by a guess.
  const std::filesystem::path saved = dir() / "identification.json";
  std::ifstream in(saved);
  if (!in) {
    return;
  }
  try {
    result_ = json::parse(in);
    if (!result_.is_object() || !result_.contains("profile") || !result_.contains("parameters")) {
      throw std::runtime_error("it holds no profile and parameters");
    }
    state_ = IdentificationState::kCompleted;
    message_ = "loaded from " + saved.string();
  } catch (const std::exception& e) {
    result_ = json();
    log(kLogWarning, "identification: " + saved.string() + " does not load: " + e.what() +
                         " (left as it is; the next identification replaces it)");
  }
}

Identifications::~Identifications() {
  if (worker_.joinable()) {
    worker_.join();
  }
}

void Identifications::start(const IdentificationRequest& request) {
  const MutexLock order(starts_);
  {
    const MutexLock lock(mutex_);
    if (state_ == IdentificationState::kRecording || state_ == IdentificationState::kFitting) {
      throw Refused(Refusal::kIdentifying,
                    std::string("an identification is ") +
                        (state_ == IdentificationState::kRecording ? "recording" : "fitting") +
                        " already; POST /api/v1/identification/stop ends a recording");
    }
  }
  const LoopStatus st = loop_.status();
  if (st.mode == Mode::kLearn) {
    throw Refused(Refusal::kLearning,
                  "a learning session is running; POST /api/v1/trials/stop first");
  }
  refuse_unless_drivable(loop_, st, closing_, "identification", "identifying");
  const ExperimentConfig config = config_.read([](const ServeConfig& c) { return c.experiment; });
  const std::int32_t started_before = st.identifications_started;
  ExcitationParams excitation;
  excitation.duration_s = request.duration_s;
  excitation.period_s = request.period_s;
  excitation.amplitude_rad = request.amplitude_rad;
  excitation.seed = request.seed != 0 ? request.seed : static_cast<std::uint64_t>(config.run.seed);
  // The excitation's LQR holds the ball on the configured model, as --serial's does.
  OwnedCommand command(cmd::StartIdentification{
      new IdentificationRun(excitation, config.plant, config.sensor)});  // NOLINT: owned
  {
    // Recording from before the post, so that however soon the loop hands the run back, ended()
    // finds it recording; a refusal puts back what was before.
    const MutexLock lock(mutex_);
    if (worker_.joinable()) {
      worker_.join();  // the last fit has ended (its state says so): its thread is done
    }
    before_ = Shown{state_, request_, started_at_, ended_at_, message_};
    state_ = IdentificationState::kRecording;
    request_ = request;
    request_.seed = excitation.seed;
    started_at_ = utc_timestamp();
    ended_at_.clear();
    message_.clear();
    recorded_under_ = calibration_.versioned();
  }
  const std::uint64_t ticket = loop_.post(std::move(command));
  if (ticket == 0) {
    restore_if_recording();
    throw Refused(Refusal::kBusy, "the control loop's command queue is full; try again");
  }
  const auto applied = loop_.wait_applied(ticket);
  if (!applied) {
    // Still queued: the loop runs it when it comes back, or hands it back refused.
    throw Refused(Refusal::kLoopStalled, "the control loop did not take the request in time");
  }
  if (applied->identifications_started == started_before) {
    // Something changed in between (a session, a fault); the run comes back refused.
    restore_if_recording();
    throw Refused(Refusal::kRejected, "the control loop did not start the identification (mode " +
                                          std::string(mode_name(applied->mode)) + ")");
  }
  log(kLogInfo, "identification: recording " + fixed(request.duration_s, 0) + " s at " +
                    shortest(request.period_s) + " s");
}

void Identifications::restore_if_recording() {
  const MutexLock lock(mutex_);
  if (state_ == IdentificationState::kRecording) {
    state_ = before_.state;
    request_ = before_.request;
    started_at_ = before_.started_at;
    ended_at_ = before_.ended_at;
    message_ = before_.message;
  }
}

void Identifications::stop() {
  if (loop_.status().mode != Mode::kIdentify) {
    throw Refused(Refusal::kNotIdentifying, "no identification is recording");
  }
  const std::uint64_t ticket = loop_.post(cmd::StopIdentification{});
  if (ticket == 0) {
    throw Refused(Refusal::kBusy, "the control loop's command queue is full; try again");
  }
  if (!loop_.wait_applied(ticket)) {
    throw Refused(Refusal::kLoopStalled, "the control loop did not take the stop in time");
  }
}

void Identifications::ended(std::unique_ptr<IdentificationRun> run) {
  const IdentificationEnd how = run->how_ended();
  if (how == IdentificationEnd::kRefused) {
    restore_if_recording();  // start() says so to its caller, or said so; what was before stays
    return;
  }
  const MutexLock lock(mutex_);
  ended_at_ = utc_timestamp();
  resumed_mode_ = run->resumed() ? std::string(mode_name(*run->resumed())) : std::string();
  if (!resumed_mode_.empty()) {
    log(kLogInfo, "identification ended: the loop is back in " + resumed_mode_);
  }
  const std::string recorded = fixed(static_cast<double>(run->rows()) * run->params().period_s, 1) +
                               " s of " + fixed(run->params().duration_s, 0) + " s recorded";
  if (how == IdentificationEnd::kStopped || how == IdentificationEnd::kFaulted) {
    state_ = how == IdentificationEnd::kStopped ? IdentificationState::kStopped
                                                : IdentificationState::kFaulted;
    message_ = (how == IdentificationEnd::kStopped
                    ? std::string(run->fault() == Fault::kEstop ? "e-stopped" : "stopped")
                    : "the plant faulted (" +
                          std::string(kFaultNames[static_cast<std::size_t>(run->fault())]) + ")") +
               " after " + recorded + "; nothing fitted, the last result kept";
    log(kLogWarning, "identification: " + message_);
    return;
  }
  state_ = IdentificationState::kFitting;
  fit_started_ns_ = monotonic_ns();
  if (loop_.plant().kind() != PlantKind::kSim) {
    if (const char* why =
            uneven_record(run->late_periods(), run->worst_late_s(),
                          static_cast<std::size_t>(run->periods()), run->params().period_s)) {
      message_ = "warning: " + std::string(why) + " (worst " +
                 fixed(run->worst_late_s() * 1000.0, 1) +
                 " ms); the fit assumes even periods, so take the record again";
    }
  }
  if (worker_.joinable()) {
    worker_.join();
  }
  worker_ = std::thread([this, r = std::move(run)]() mutable { fit(std::move(r)); });
}

void Identifications::fit(std::unique_ptr<IdentificationRun> run) {
  const ExperimentConfig config = config_.read([](const ServeConfig& c) { return c.experiment; });
  const bool simulated = loop_.plant().kind() == PlantKind::kSim;
  const IdentRecord record = run->record();
  run.reset();
  // As `qbeamd identify`: a simulated record is fitted from the declared defaults and compared
  // with the simulation's parameters, a rig's from the configured model.
  IdentifyOptions options;
  options.cancelled = [this] { return closing_.load(); };
  options.initial_delay_s = simulated ? 0.0 : config.sensor.delay_s;
  // On a rig the fit finds the linkage too (eq. I1), as `qbeamd identify --serial` does.
  options.fit_gain = !simulated;
  const BallBeamParams initial = simulated ? declared_fit_start(config.plant) : config.plant;
  IdentificationState state = IdentificationState::kCompleted;
  std::string message;
  std::string linkage_said;
  json doc;
  try {
    const IdentificationResult result = identify(record, initial, options);
    if (simulated) {
      doc = identification_json(record, result, config, 0.0, std::nullopt);
      write_identification(dir(), record, result, doc);
    } else {
      linkage_said = fit_rig(record, result, config, doc);
    }
  } catch (const IdentificationCancelled&) {
    state = IdentificationState::kFailed;
    message = "the daemon shut down during the fit; nothing saved";
  } catch (const std::exception& e) {
    state = IdentificationState::kFailed;
    message = std::string("the fit failed: ") + e.what();
  }
  const MutexLock lock(mutex_);
  state_ = state;
  ended_at_ = utc_timestamp();
  if (state == IdentificationState::kCompleted) {
    result_ = std::move(doc);
    if (!linkage_said.empty()) {
      message_ = message_.empty() ? linkage_said : message_ + "; " + linkage_said;
      log(kLogInfo, "identification: " + linkage_said);
    }
    log(kLogInfo, "identification: fitted in " +
                      fixed(static_cast<double>(monotonic_ns() - fit_started_ns_) * 1e-9, 1) +
                      " s, validation residual " +
                      fixed(result_.at("validation_rms_cm").get<double>(), 3) + " cm; saved in " +
                      dir().string());
  } else {
    message_ = message;
    log(kLogErr, "identification: " + message);
  }
}

std::string Identifications::fit_rig(const IdentRecord& record, const IdentificationResult& result,
                                     const ExperimentConfig& config, json& doc) {
  const double configured_rad = config.plant.angle_limit_rad;
  const CalibrationState::Versioned recorded = [this] {
    const MutexLock lock(mutex_);
    return recorded_under_;
  }();
  if (calibration_.versioned().version != recorded.version) {
    throw std::runtime_error(
        "calibration.json was replaced while the identification recorded or fitted, so the "
        "record is not of the calibration in use; nothing saved: identify again");
  }
  const Calibration& before = recorded.calibration;
  const IdentifiedLinkage linkage =
      identified_linkage(before, result.command_gain, result.level_offset_rad, configured_rad);
  const auto unusable = validate(linkage.after, config.plant.beam_length_m, configured_rad);
  const bool apply = linkage.corrected && !unusable;
  // A rig's profile holds its angle limit: what the calibration it will run lets the servo reach.
  doc = identification_json(
      record, result, std::nullopt, 0.0,
      effective_angle_limit_rad(apply ? linkage.after : before, configured_rad));
  doc["linkage"] = linkage_to_json(linkage);
  doc["linkage"]["corrected"] = apply;
  write_identification(dir(), record, result, doc);
  if (!linkage.corrected) {
    return "";
  }
  if (unusable) {
    return "the linkage the fit found (" + linkage_found_text(linkage) +
           ") is not one the servo can drive: " + *unusable + "; calibration.json unchanged";
  }
  const std::filesystem::path kept = dir() / "calibration.before.json";
  if (!calibration_.replace_unchanged_since(recorded.version, linkage.after,
                                            state_dir_ / "calibration.json", kept, loop_.plant())) {
    throw std::runtime_error(
        "calibration.json was replaced while the fit was saved, so the linkage it found (" +
        linkage_found_text(linkage) + ") is not applied and " + dir().string() +
        " holds a fit of the calibration before: identify again");
  }
  return "linkage corrected (" + linkage_found_text(linkage) +
         "): " + linkage_change_text(linkage) +
         "; calibration.json saved and applied, the one before as " + kept.string();
}

IdentificationState Identifications::state() const {
  const MutexLock lock(mutex_);
  return state_;
}

json Identifications::resumed_mode() const {
  const MutexLock lock(mutex_);
  return resumed_mode_.empty() ? json(nullptr) : json(resumed_mode_);
}

json Identifications::describe() const {
  const LoopStatus st = loop_.status();
  const MutexLock lock(mutex_);
  json out{{"state", kIdentificationStateNames[static_cast<std::size_t>(state_)]},
           {"message", message_.empty() ? json(nullptr) : json(message_)},
           {"started_at", started_at_.empty() ? json(nullptr) : json(started_at_)},
           {"ended_at", ended_at_.empty() ? json(nullptr) : json(ended_at_)},
           {"resumed_mode", resumed_mode_.empty() ? json(nullptr) : json(resumed_mode_)}};
  if (!started_at_.empty()) {
    out["request"] = {{"duration_s", request_.duration_s},
                      {"period_s", request_.period_s},
                      {"amplitude_deg", request_.amplitude_rad * kDegPerRad},
                      {"seed", request_.seed}};
  }
  if (state_ == IdentificationState::kRecording) {
    const double total = std::max(1, st.identification_periods);
    out["progress"] = static_cast<double>(st.identification_rows) / total;
    out["recorded_s"] = static_cast<double>(st.identification_rows) * request_.period_s;
  } else if (state_ == IdentificationState::kFitting) {
    out["fitting_s"] = static_cast<double>(monotonic_ns() - fit_started_ns_) * 1e-9;
  }
  out["result"] = result_.is_null() ? json(nullptr) : result_;
  out["saved_in"] = result_.is_null() ? json(nullptr) : json(dir().string());
  return out;
}

std::optional<json> Identifications::profile() const {
  const MutexLock lock(mutex_);
  if (result_.is_null()) {
    return std::nullopt;
  }
  return result_.at("profile");
}

}  // namespace qbeam::daemon
