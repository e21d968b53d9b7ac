#include "supervisor/commissioning.hpp"

#include "common/atomic_file.hpp"
#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "supervisor/refusal.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

/// The most lines of the command's output kept: a commissioning prints 20-40.
constexpr std::size_t kKeptLines = 400;

json request_json(const CommissionRequest& r) {
  return json{{"seed", r.seed ? json(*r.seed) : json(nullptr)},
              {"duration_s", r.duration_s},
              {"attempts", r.attempts},
              {"preset", r.preset.empty() ? json(nullptr) : json(r.preset)},
              {"hold_s", r.hold_s}};
}

}  // namespace

Commissioning::Commissioning(fs::path state_dir, bool rig)
    : state_dir_(std::move(state_dir)), rig_(rig) {
  std::error_code ec;
  if (!fs::exists(last_file(), ec)) {
    return;
  }
  try {
    const json last = json::parse(read_text_file(last_file()));
    const std::string state = last.at("state").get<std::string>();
    const MutexLock lock(mutex_);
    for (std::size_t i = 0; i < kCommissioningStateNames.size(); ++i) {
      if (kCommissioningStateNames[i] == state) {
        state_ = static_cast<CommissioningState>(i);
      }
    }
    const auto text = [&last](const char* key) {
      return last.contains(key) && last.at(key).is_string() ? last.at(key).get<std::string>()
                                                            : std::string();
    };
    request_ = last.value("request", json(nullptr));
    started_at_ = text("started_at");
    ended_at_ = text("ended_at");
    stopped_by_ = text("stopped_by");
    step_ = last.contains("step") && last.at("step").is_number_integer()
                ? last.at("step").get<int>()
                : 0;
    if (last.contains("exit_status") && last.at("exit_status").is_number_integer()) {
      exit_status_ = last.at("exit_status").get<int>();
    }
    lines_ = last.value("lines", std::vector<std::string>{});
    if (state_ == CommissioningState::kStarting || state_ == CommissioningState::kRunning) {
      state_ = CommissioningState::kFailed;
      lines_.emplace_back("the daemon ended while the commissioning ran");
    }
  } catch (const std::exception& e) {
    log(kLogWarning, last_file().string() + " does not read (" + e.what() +
                         "): the last commissioning is not shown");
  }
}

fs::path Commissioning::last_file() const { return state_dir_ / "commissioning" / "last.json"; }

void Commissioning::request(const CommissionRequest& request) {
  if (!rig_) {
    throw Refused(Refusal::kNotARig,
                  "commissioning needs the rig (qbeamd serve --plant firmata --serial DEVICE); "
                  "this daemon runs the simulated plant");
  }
  const MutexLock lock(mutex_);
  if (state_ == CommissioningState::kStarting || state_ == CommissioningState::kRunning) {
    throw Refused(Refusal::kCommissioning,
                  "a commissioning is under way (GET /api/v1/commissioning shows it; POST "
                  "/api/v1/commissioning/stop stops it)");
  }
  state_ = CommissioningState::kStarting;
  pending_ = request;
  request_ = request_json(request);
  started_at_ = utc_timestamp();
  ended_at_.clear();
  stopped_by_.clear();
  step_ = 0;
  exit_status_.reset();
  lines_.clear();
  stop_asked_.store(false);
}

std::optional<CommissionRequest> Commissioning::take_request() {
  const MutexLock lock(mutex_);
  auto taken = pending_;
  pending_.reset();
  return taken;
}

bool Commissioning::under_way() const {
  const CommissioningState s = state();
  return s == CommissioningState::kStarting || s == CommissioningState::kRunning;
}

CommissioningState Commissioning::state() const {
  const MutexLock lock(mutex_);
  return state_;
}

int Commissioning::step() const {
  const MutexLock lock(mutex_);
  return step_;
}

void Commissioning::running() {
  std::string text;
  {
    const MutexLock lock(mutex_);
    state_ = CommissioningState::kRunning;
    text = describe_locked().dump(2) + "\n";
  }
  save(text);  // a daemon that ends meanwhile shows it as failed at its next start
}

void Commissioning::save(const std::string& text) const {
  try {
    fs::create_directories(last_file().parent_path());
    write_file_atomically(last_file(), text);
  } catch (const std::exception& e) {
    log(kLogWarning, std::string("commissioning: its record was not saved: ") + e.what());
  }
}

void Commissioning::line(const std::string& text) {
  const MutexLock lock(mutex_);
  constexpr std::string_view kStep = "step ";
  if (text.rfind(kStep, 0) == 0 && text.size() > kStep.size() && text[kStep.size()] >= '1' &&
      text[kStep.size()] <= '4') {
    step_ = text[kStep.size()] - '0';
  }
  if (lines_.size() < kKeptLines) {
    lines_.push_back(text);
  }
}

void Commissioning::ask_stop(const std::string& why) {
  const MutexLock lock(mutex_);
  if (state_ != CommissioningState::kStarting && state_ != CommissioningState::kRunning) {
    throw Refused(Refusal::kNotCommissioning, "no commissioning is under way");
  }
  if (stopped_by_.empty()) {
    stopped_by_ = why;
  }
  stop_asked_.store(true);
}

void Commissioning::ended(int exit_status) {
  std::string text;
  {
    const MutexLock lock(mutex_);
    exit_status_ = exit_status;
    ended_at_ = utc_timestamp();
    state_ = exit_status == 0     ? CommissioningState::kCompleted
             : stop_asked_.load() ? CommissioningState::kStopped
                                  : CommissioningState::kFailed;
    text = describe_locked().dump(2) + "\n";
  }
  save(text);
}

json Commissioning::describe() const {
  const MutexLock lock(mutex_);
  return describe_locked();
}

json Commissioning::describe_locked() const {
  constexpr std::array<std::string_view, 5> kSteps{"", "identify", "learn", "deploy", "verify"};
  json out{
      {"state", kCommissioningStateNames[static_cast<std::size_t>(state_)]},
      {"step", step_ == 0 ? json(nullptr) : json(step_)},
      {"step_name", step_ == 0 ? json(nullptr) : json(kSteps[static_cast<std::size_t>(step_)])},
      {"request", request_},
      {"started_at", started_at_.empty() ? json(nullptr) : json(started_at_)},
      {"ended_at", ended_at_.empty() ? json(nullptr) : json(ended_at_)},
      {"stopped_by", stopped_by_.empty() ? json(nullptr) : json(stopped_by_)},
      {"exit_status", exit_status_ ? json(*exit_status_) : json(nullptr)},
      {"lines", lines_}};
  return out;
}

std::vector<std::string> Commissioning::command_args(const CommissionRequest& request,
                                                     const std::string& serial,
                                                     const std::string& state_dir,
                                                     const std::string& config_file,
                                                     const std::vector<std::string>& assignments) {
  std::vector<std::string> args{"commission",
                                "--serial",
                                serial,
                                "--state-dir",
                                state_dir,
                                "--duration-s",
                                shortest(request.duration_s),
                                "--attempts",
                                std::to_string(request.attempts),
                                "--hold-s",
                                shortest(request.hold_s)};
  if (!config_file.empty()) {
    args.insert(args.end(), {"--config", config_file});
  }
  if (request.seed) {
    args.insert(args.end(), {"--seed", std::to_string(*request.seed)});
  }
  if (!request.preset.empty()) {
    args.insert(args.end(), {"--preset", request.preset});
  }
  for (const auto& assignment : assignments) {
    args.insert(args.end(), {"--set", assignment});
  }
  return args;
}

}  // namespace qbeam::daemon
