#include "supervisor/state_store.hpp"

#include <sys/statvfs.h>

#include <chrono>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/atomic_file.hpp"
#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "qbeam/api/json_codec.hpp"

namespace qbeam::daemon {

namespace fs = std::filesystem;
using nlohmann::json;

StateStore::StateStore(fs::path dir, double reserve_bytes)
    : dir_(std::move(dir)), reserve_bytes_(reserve_bytes) {
  health_.reserve_bytes = reserve_bytes;
}

void StateStore::remove_temporaries() const {
  for (const fs::path& dir : {dir_, dir_ / "trials"}) {
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      if (entry.path().filename().string().find(".tmp.") != std::string::npos) {
        fs::remove(entry.path(), ec);
      }
    }
  }
}

void StateStore::move_aside(const fs::path& path, const std::string& why) {
  const auto stamp = std::chrono::duration_cast<std::chrono::seconds>(
                         std::chrono::system_clock::now().time_since_epoch())
                         .count();
  const fs::path aside = path.string() + ".corrupt-" + std::to_string(stamp);
  std::error_code ec;
  fs::rename(path, aside, ec);
  log(kLogErr, path.string() + ": " + why + "; moved to " + aside.string());
}

bool StateStore::save(const fs::path& path, const std::string& text, const char* what) {
  std::string error;
  try {
    write_file_atomically(path, text);
  } catch (const std::exception& e) {
    error = e.what();
    log(kLogErr, std::string("cannot save ") + what + ": " + error);
  }
  note_save(what, error);
  return error.empty();
}

void StateStore::save_q(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
  const MutexLock lock(q_writers_);
  write_q(q, visits);
}

void StateStore::write_q(const Eigen::MatrixXd& q, const Eigen::MatrixXi& visits) {
  // A failure keeps the last good file (the write is atomic) and is retried at the next trial end.
  (void)save(dir_ / "q.json", api::q_table_to_json(q, visits).dump() + "\n", "q");
}

void StateStore::save_network(const std::string& document) {
  (void)save(dir_ / "network.json", document + "\n", "network");
}

bool StateStore::room_for_logs() {
  struct statvfs fs_stat {};
  if (reserve_bytes_ <= 0.0 || ::statvfs(dir_.c_str(), &fs_stat) != 0) {
    return true;  // no reserve asked, or nothing to tell: write, and let a failure say so
  }
  const double free_bytes =
      static_cast<double>(fs_stat.f_bavail) * static_cast<double>(fs_stat.f_frsize);
  const bool room = free_bytes >= reserve_bytes_;
  const MutexLock lock(mutex_);
  if (!room && !health_.logs_paused) {
    const std::string why = "trial logs paused: " + fixed(free_bytes / 1024.0, 0) +
                            " KiB free on the state directory, below the reserve of " +
                            fixed(reserve_bytes_ / 1024.0, 0) + " KiB kept for Q and the network";
    log(kLogWarning, why);
    mark_unsaved_locked("trial_logs", why);  // skipped on purpose: not a failed write
  } else if (room && health_.logs_paused) {
    log(kLogInfo, "trial logs resumed: " + fixed(free_bytes / 1024.0, 0) + " KiB free");
  }
  health_.logs_paused = !room;
  return room;
}

void StateStore::note_save(const char* what, const std::string& error) {
  const MutexLock lock(mutex_);
  note_save_locked(what, error);
}

void StateStore::note_save_locked(const char* what, const std::string& error) {
  if (error.empty()) {
    if (health_.unsaved.erase(what) > 0 && health_.unsaved.empty()) {
      health_.failing_since.clear();
      log(kLogInfo, std::string("saving again: ") + what + " written");
    }
    return;
  }
  ++health_.failures;
  mark_unsaved_locked(what, error);
}

void StateStore::mark_unsaved_locked(const char* what, const std::string& why) {
  if (health_.unsaved.empty()) {
    health_.failing_since = utc_timestamp();
  }
  health_.unsaved.insert(what);
  health_.last_error = why;
}

void StateStore::set_unwritable(const std::string& error) {
  const MutexLock lock(mutex_);
  health_.writable = false;
  health_.last_error = error;
  health_.failing_since = utc_timestamp();
}

PersistenceHealth StateStore::health() const {
  const MutexLock lock(mutex_);
  return health_;
}

std::optional<std::pair<Eigen::MatrixXd, Eigen::MatrixXi>> StateStore::load_q(
    const LearningSpace& space) const {
  const fs::path file = dir_ / "q.json";
  if (!fs::exists(file)) {
    return std::nullopt;
  }
  Eigen::MatrixXd q;
  Eigen::MatrixXi visits;
  std::optional<std::string> error;
  try {
    std::ifstream in(file);
    error = api::q_table_from_json(json::parse(in), space.states(), space.actions(), q, visits);
  } catch (const std::exception& e) {
    error = e.what();
  }
  if (error) {
    move_aside(file, *error);
    return std::nullopt;
  }
  log(kLogInfo, "loaded Q from " + file.string());
  return std::make_pair(std::move(q), std::move(visits));
}

std::optional<Mlp> StateStore::load_network(int inputs) const {
  const fs::path file = dir_ / "network.json";
  if (!fs::exists(file)) {
    return std::nullopt;
  }
  std::string error;
  try {
    std::ifstream in(file);
    if (auto network = api::network_from_json(json::parse(in), inputs, error)) {
      log(kLogInfo, "loaded the network from " + file.string());
      return network;
    }
  } catch (const std::exception& e) {
    error = e.what();
  }
  move_aside(file, error);
  return std::nullopt;
}

}  // namespace qbeam::daemon
