#include "supervisor/session_log.hpp"

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "common/atomic_file.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "common/trial_id.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kIndexHeader = "file,session,trial,iterations,ended,return,start_cm\n";
constexpr const char* kTrialHeader = "iteration,t_s,position_cm,velocity_cm_s,angle_deg\n";

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream fields(line);
  std::string field;
  while (std::getline(fields, field, ',')) {
    cells.push_back(field);
  }
  return cells;
}

std::optional<SessionState> state_named(const std::string& name) {
  for (std::size_t i = 0; i < kSessionStateNames.size(); ++i) {
    if (kSessionStateNames[i] == name) {
      return static_cast<SessionState>(i);
    }
  }
  return std::nullopt;
}

}  // namespace

json session_json(const SessionRecord& s) {
  return json{{"id", s.id},
              {"state", kSessionStateNames[static_cast<std::size_t>(s.state)]},
              {"trials", s.trials},
              {"seed", s.seed},
              {"max_iterations", s.max_iterations},
              {"settle_iterations", s.settle_iterations},
              {"started_at", s.started_at},
              {"ended_trials", s.ended_trials},
              {"settled_trials", s.settled_trials},
              {"round", s.round},
              {"restarts", s.restarts},
              {"rounds_trials", s.rounds_trials},
              {"outcome", s.outcome.empty() ? json(nullptr) : json(s.outcome)}};
}

json trial_json(const TrialRecord& t) {
  return json{{"id", t.id},
              {"session", t.session},
              {"trial", t.trial},
              {"iterations", t.iterations},
              {"ended", t.ended},
              {"return", t.trial_return},
              {"start_cm", t.start_cm}};
}

void SessionLog::load() {
  const fs::path dir = store_.dir() / "trials";
  const fs::path index = dir / "index.csv";
  const MutexLock lock(mutex_);
  if (fs::exists(index)) {
    std::istringstream in(read_text_file(index));
    std::string line;
    std::getline(in, line);
    if (line + "\n" != kIndexHeader) {
      StateStore::move_aside(index, "not a trial index (header '" + line + "')");
    } else {
      index_ = std::string(kIndexHeader);
      while (std::getline(in, line)) {
        const auto cells = split_csv_line(line);
        try {
          if (cells.size() != 7 || cells[0].size() != 15) {
            throw std::invalid_argument("7 fields");
          }
          trials_.push_back(TrialRecord{cells[0].substr(0, 11), std::stoi(cells[1]),
                                        std::stoi(cells[2]), std::stoi(cells[3]), cells[4],
                                        std::stod(cells[5]), std::stod(cells[6])});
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
      const json doc = json::parse(read_text_file(sessions));
      for (const auto& s : doc.at("sessions")) {
        SessionRecord r;
        r.id = s.at("id").get<int>();
        const auto state = state_named(s.at("state").get<std::string>());
        if (!state) {
          throw std::invalid_argument("session " + std::to_string(r.id) + ": no such state '" +
                                      s.at("state").get<std::string>() + "'");
        }
        // A session that was open when the daemon stopped did not finish.
        r.state = *state == SessionState::kRunning || *state == SessionState::kPending
                      ? SessionState::kStopped
                      : *state;
        r.trials = s.at("trials").get<int>();
        r.seed = s.at("seed").get<std::uint64_t>();
        r.max_iterations = s.at("max_iterations").get<int>();
        r.settle_iterations = s.at("settle_iterations").get<int>();
        r.started_at = s.at("started_at").get<std::string>();
        r.ended_trials = s.at("ended_trials").get<int>();
        r.settled_trials = s.at("settled_trials").get<int>();
        // Written since learn.until: absent from older files.
        r.round = s.value("round", 1);
        r.restarts = s.value("restarts", 0);
        r.rounds_trials = s.value("rounds_trials", 0);
        if (const auto o = s.find("outcome"); o != s.end() && o->is_string()) {
          r.outcome = o->get<std::string>();
        }
        sessions_.push_back(r);
      }
    } catch (const std::exception& e) {
      sessions_.clear();
      StateStore::move_aside(sessions, e.what());
    }
  }
  // Sessions the index knows but sessions.json does not (older state directories).
  for (const auto& t : trials_) {
    if (sessions_.empty() || sessions_.back().id < t.session) {
      SessionRecord r;
      r.id = t.session;
      r.state = SessionState::kStopped;
      sessions_.push_back(r);
    }
  }
  // A crash after a trial's index line and before its session's counts (record_trial's order):
  // the trials on record count. Fewer listed than counted is the logs' pause, and stays.
  for (auto& s : sessions_) {
    int listed = 0;
    int settled = 0;
    for (const auto& t : trials_) {
      if (t.session == s.id) {
        ++listed;
        settled += t.ended == "settled" ? 1 : 0;
      }
    }
    s.ended_trials = std::max(s.ended_trials, listed);
    s.settled_trials = std::max(s.settled_trials, settled);
  }
}

void SessionLog::add_samples(std::span<const TelemetrySample> samples) {
  const MutexLock lock(mutex_);
  for (const auto& sample : samples) {
    if (sample.mode != Mode::kLearn || sample.trial < 0) {
      continue;
    }
    std::string& csv = rows_[sample.trial];
    if (csv.empty()) {
      csv = kTrialHeader;
    }
    csv += std::to_string(sample.iteration) + ',' + fixed(sample.time_s, 4) + ',' +
           fixed(sample.position_m * kCmPerM, 3) + ',' + fixed(sample.velocity_m_s * kCmPerM, 3) +
           ',' + fixed(sample.angle_rad * kDegPerRad, 3) + '\n';
  }
}

void SessionLog::record_trial(const TrialSummary& trial, int loop_trials) {
  const std::string ended(kTrialEndNames[static_cast<std::size_t>(trial.ended)]);
  log(kLogInfo, "trial " + std::to_string(trial.trial + 1) + ": " +
                    std::to_string(trial.iterations) + " iterations, " + ended + " (start " +
                    fixed(trial.start_m * kCmPerM, 1) + " cm)");
  std::string rows;
  std::string index;
  std::string id;
  {
    const MutexLock lock(mutex_);
    if (sessions_.empty() || sessions_.back().state != SessionState::kRunning) {
      // A session the API did not start (should not happen): give it a record all the same.
      SessionRecord r;
      r.id = sessions_.empty() ? 1 : sessions_.back().id + 1;
      r.state = SessionState::kRunning;
      r.trials = loop_trials;
      sessions_.push_back(r);
    }
    SessionRecord& session = sessions_.back();
    id = trial_id(session.id, trial.trial + 1);
    const TrialRecord record{id,    session.id,         trial.trial + 1,        trial.iterations,
                             ended, trial.trial_return, trial.start_m * kCmPerM};
    trials_.push_back(record);
    ++session.ended_trials;
    session.settled_trials += trial.ended == TrialEnd::kSettled ? 1 : 0;
    rows = std::move(rows_[trial.trial]);
    rows_.erase(trial.trial);
    if (index_.empty()) {
      index_ = kIndexHeader;
    }
    index_ += id + ".csv," + std::to_string(record.session) + ',' + std::to_string(record.trial) +
              ',' + std::to_string(record.iterations) + ',' + ended + ',' +
              fixed(record.trial_return, 1) + ',' + fixed(record.start_cm, 2) + '\n';
    index = index_;
  }
  // The trial's log and the index first, then the session's counts: a crash between them leaves
  // a trial listed that its session does not count yet, which load() reconciles, never a count
  // that no trial on record backs. The logs give way to Q and the network: below the reserve
  // they pause, and only the counts are written.
  if (store_.room_for_logs()) {
    const fs::path dir = store_.dir() / "trials";
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (store_.save(dir / (id + ".csv"), rows, "trial_logs")) {
      (void)store_.save(dir / "index.csv", index, "trial_logs");
      on_disk_.push_back(id + ".csv");
      prune_logs();
    }
  }
  const MutexLock lock(mutex_);
  write_sessions_locked();
}

void SessionLog::prune_logs() {
  if (keep_files_ <= 0) {
    return;
  }
  const fs::path dir = store_.dir() / "trials";
  if (!listed_) {
    // Once: what earlier runs left, oldest first (trial ids sort in the order they were made).
    listed_ = true;
    std::vector<std::string> found;
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      const std::string name = entry.path().filename().string();
      if (name.size() == 15 && name.ends_with(".csv") && name != "index.csv") {
        found.push_back(name);
      }
    }
    std::sort(found.begin(), found.end());
    on_disk_.assign(found.begin(), found.end());
  }
  std::size_t removed = 0;
  while (on_disk_.size() > static_cast<std::size_t>(keep_files_)) {
    std::error_code ec;
    fs::remove(dir / on_disk_.front(), ec);
    on_disk_.pop_front();
    ++removed;
  }
  if (removed > 0 && !pruned_said_) {
    pruned_said_ = true;
    log(kLogInfo, "trial logs: keeping the newest " + std::to_string(keep_files_) +
                      " (serve.trial_logs_keep); older ones are deleted as new ones are written");
  }
}

void SessionLog::write_sessions_locked() {
  json list = json::array();
  for (const auto& s : sessions_) {
    list.push_back(session_json(s));
  }
  std::string error;
  try {
    const fs::path dir = store_.dir() / "trials";
    fs::create_directories(dir);
    write_file_atomically(dir / "sessions.json",
                          json{{"format", "qbeam-sessions-1"}, {"sessions", list}}.dump(1) + "\n");
  } catch (const std::exception& e) {
    error = e.what();
    log(kLogErr, std::string("cannot save sessions: ") + error);
  }
  store_.note_save("sessions", error);
}

bool SessionLog::update_last(const std::function<bool(SessionRecord*)>& change) {
  const MutexLock lock(mutex_);
  const bool changed = change(sessions_.empty() ? nullptr : &sessions_.back());
  if (changed) {
    write_sessions_locked();
  }
  return changed;
}

SessionRecord SessionLog::open(
    SessionRecord record,
    const std::function<void(const SessionRecord* last, SessionRecord& next)>& check) {
  const MutexLock lock(mutex_);
  check(sessions_.empty() ? nullptr : &sessions_.back(), record);
  record.id = sessions_.empty() ? 1 : sessions_.back().id + 1;
  rows_.clear();
  sessions_.push_back(record);
  return record;
}

std::optional<SessionRecord> SessionLog::last() const {
  const MutexLock lock(mutex_);
  if (sessions_.empty()) {
    return std::nullopt;
  }
  return sessions_.back();
}

std::vector<SessionRecord> SessionLog::sessions() const {
  const MutexLock lock(mutex_);
  return sessions_;
}

std::pair<std::vector<TrialRecord>, std::size_t> SessionLog::trials(std::size_t offset,
                                                                    std::size_t limit) const {
  const MutexLock lock(mutex_);
  std::vector<TrialRecord> page;
  for (std::size_t i = offset; i < trials_.size() && i < offset + limit; ++i) {
    page.push_back(trials_[i]);
  }
  return {page, trials_.size()};
}

std::optional<TrialRecord> SessionLog::find_trial(const std::string& id) const {
  const MutexLock lock(mutex_);
  for (const auto& t : trials_) {
    if (t.id == id) {
      return t;
    }
  }
  return std::nullopt;
}

std::optional<std::pair<SessionRecord, std::vector<TrialRecord>>> SessionLog::last_with_trials()
    const {
  const MutexLock lock(mutex_);
  if (sessions_.empty()) {
    return std::nullopt;
  }
  std::vector<TrialRecord> ended;
  for (auto it = trials_.rbegin(); it != trials_.rend() && it->session == sessions_.back().id;
       ++it) {
    ended.push_back(*it);
  }
  std::reverse(ended.begin(), ended.end());
  return std::make_pair(sessions_.back(), std::move(ended));
}

std::optional<std::string> SessionLog::csv(const std::string& id, int running_trial) const {
  {
    const MutexLock lock(mutex_);
    if (!sessions_.empty() && running_trial >= 0 &&
        id == trial_id(sessions_.back().id, running_trial + 1)) {
      auto it = rows_.find(running_trial);
      return it == rows_.end() ? std::string() : it->second;
    }
  }
  const fs::path file = store_.dir() / "trials" / (id + ".csv");
  if (!fs::is_regular_file(file)) {
    return std::nullopt;
  }
  return read_text_file(file);
}

}  // namespace qbeam::daemon
