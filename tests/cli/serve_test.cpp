// `qbeamd serve` as systemd and a person run it: the real binary, real signals, a real
// NOTIFY_SOCKET, a real state directory.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "support/daemon_process.hpp"
#include "support/temp_dir.hpp"
#include "support/timing_judge.hpp"

namespace qbeam {
namespace {

namespace fs = std::filesystem;

using test::slurp;

class Serve : public test::TempDirTest {
 protected:
  /// Starts qbeamd with `args`; stderr goes to dir_/stderr. Tests run in parallel: no fixed
  /// port unless a test asks for one. A session is one round of its trials (learn.until=trials)
  /// unless the test's own --set says otherwise.
  pid_t spawn(std::vector<std::string> args, const std::vector<std::string>& env = {}) {
    if (!args.empty() && args[0] == "serve") {
      args.insert(args.begin() + 1, {"--set", "learn.until=trials"});
      if (std::find(args.begin(), args.end(), "--http") == args.end()) {
        args.insert(args.end(), {"--http", "off"});
      }
    }
    return test::spawn_qbeamd(args, dir_ / "stderr", env);
  }

  /// Waits for exit up to `timeout`; returns the exit status, or -1 (and kills it) on timeout.
  static int wait_exit(pid_t pid, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    int status = 0;
    while (std::chrono::steady_clock::now() < deadline) {
      if (waitpid(pid, &status, WNOHANG) == pid) {
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
    return -1;
  }

  std::string state() const { return (dir_ / "state").string(); }

  /// A datagram socket at `path`, as systemd's NOTIFY_SOCKET, with a receive timeout; -1 on error.
  static int bind_notify_socket(const std::string& path, long timeout_us) {
    const int fd = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", path.c_str());
    if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {  // NOLINT
      return -1;
    }
    timeval timeout{0, timeout_us};
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
    return fd;
  }
};

TEST_F(Serve, LearnsAtSimSpeedAndPersistsQAndTheNetwork) {
  const pid_t pid = spawn({"serve", "--sim-speed", "400", "--state-dir", state(), "--set",
                           "learn.trials=3", "serve.duration_s=8"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(20)), 0) << slurp(dir_ / "stderr");
  const std::string log = slurp(dir_ / "stderr");
  EXPECT_NE(log.find("trial 3:"), std::string::npos) << log;
  EXPECT_NE(log.find("learning session done"), std::string::npos) << log;
  const auto q = nlohmann::json::parse(slurp(dir_ / "state" / "q.json"));
  EXPECT_EQ(q.at("format"), "qbeam-q-1");
  EXPECT_EQ(q.at("values").size(), 5U);
  const auto net = nlohmann::json::parse(slurp(dir_ / "state" / "network.json"));
  EXPECT_EQ(net.at("format"), "qbeam-mlp-1");
  // One CSV per trial plus an index whose iteration counts match the files.
  std::istringstream index(slurp(dir_ / "state" / "trials" / "index.csv"));
  std::string line;
  std::getline(index, line);
  EXPECT_EQ(line, "file,session,trial,iterations,ended,return,start_cm");
  int rows = 0;
  while (std::getline(index, line)) {
    const std::string file = line.substr(0, line.find(','));
    std::stringstream fields(line);
    std::string field;
    std::vector<std::string> cells;
    while (std::getline(fields, field, ',')) {
      cells.push_back(field);
    }
    ASSERT_EQ(cells.size(), 7U) << line;
    const std::string csv = slurp(dir_ / "state" / "trials" / file);
    const auto csv_lines = std::count(csv.begin(), csv.end(), '\n');
    // A header, the first observation, then one row per iteration.
    EXPECT_EQ(csv_lines, std::stol(cells[3]) + 2) << file;
    ++rows;
  }
  EXPECT_EQ(rows, 3);
}

/// Resident memory of a process in KiB, from /proc.
long resident_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) {
      return std::stol(line.substr(6));
    }
  }
  return -1;
}

TEST_F(Serve, SigtermLevelsStopsAndExitsZeroWithinASecond) {
  const pid_t pid =
      spawn({"serve", "--preset", "fine", "--sim-speed", "20", "--state-dir", state()});
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const long rss = resident_kib(pid);
  EXPECT_GT(rss, 0);
#if defined(QBEAM_ASAN) || defined(QBEAM_TSAN)
  // The sanitizers' shadow memory is resident too: the target is the release build's.
  EXPECT_LT(rss, 256 * 1024);
#else
  EXPECT_LT(rss, 64 * 1024) << "resident memory target: under 64 MiB";
#endif
  test::TimingJudge timing(0.2);  // a stall of a fifth of the bound could explain a miss
  const auto sent = std::chrono::steady_clock::now();
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  EXPECT_EQ(wait_exit(pid, std::chrono::seconds(5)), 0) << slurp(dir_ / "stderr");
  const double took_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - sent).count();
  timing.expect(took_s < 1.0, "exit within 1 s of SIGTERM (" + std::to_string(took_s) + " s)");
  EXPECT_TRUE(fs::exists(dir_ / "state" / "q.json"));
  EXPECT_NE(slurp(dir_ / "stderr").find("stopped on"), std::string::npos);
  QBEAM_TIMING_VERDICT(timing);
}

TEST_F(Serve, ACorruptQTableIsReportedAndMovedAsideNeverOverwrittenSilently) {
  fs::create_directories(dir_ / "state");
  std::ofstream(dir_ / "state" / "q.json")
      << "{\"format\": \"qbeam-q-1\", \"states\": 7, \"actions\": 10, \"values\": [], "
         "\"visits\": []}";
  const pid_t pid = spawn({"serve", "--sim-speed", "100", "--state-dir", state(), "--set",
                           "serve.duration_s=1", "serve.start_mode=idle"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(10)), 0);
  const std::string log = slurp(dir_ / "stderr");
  EXPECT_NE(log.find("does not match the grid"), std::string::npos) << log;
  bool aside = false;
  for (const auto& entry : fs::directory_iterator(dir_ / "state")) {
    if (entry.path().filename().string().rfind("q.json.corrupt-", 0) == 0) {
      aside = slurp(entry.path()).find("\"states\": 7") != std::string::npos;
    }
  }
  EXPECT_TRUE(aside);
}

TEST_F(Serve, TheSavedNetworkIsLoadedAndABrokenOneMovedAside) {
  pid_t pid = spawn({"serve", "--sim-speed", "400", "--state-dir", state(), "--set",
                     "learn.trials=2", "serve.duration_s=5"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(15)), 0) << slurp(dir_ / "stderr");
  const fs::path file = dir_ / "state" / "network.json";
  auto net = nlohmann::json::parse(slurp(file));
  net["b2"] = 0.125;  // a network that is ours, not the one a refit would give
  std::ofstream(file) << net.dump();
  pid = spawn({"serve", "--sim-speed", "100", "--state-dir", state(), "--set",
               "serve.start_mode=network", "serve.duration_s=1"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(10)), 0) << slurp(dir_ / "stderr");
  EXPECT_NE(slurp(dir_ / "stderr").find("loaded the network"), std::string::npos);
  EXPECT_EQ(nlohmann::json::parse(slurp(file)).at("b2"), 0.125);  // persisted as loaded

  net["w2"] = "broken";
  std::ofstream(file) << net.dump();
  pid = spawn({"serve", "--sim-speed", "100", "--state-dir", state(), "--set",
               "serve.start_mode=network", "serve.duration_s=1"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(10)), 0);
  const std::string log = slurp(dir_ / "stderr");
  EXPECT_NE(log.find("w2: expected an array of 10; moved to"), std::string::npos) << log;
  EXPECT_NE(log.find("policy installed; network fitted"), std::string::npos) << log;
}

// A restart on a state directory that holds what was learned resumes with it (a rig after a
// power cut holds the ball again); serve.resume=false learns again, and an empty one learns.
TEST_F(Serve, ARestartResumesWithWhatWasLearned) {
  pid_t pid = spawn({"serve", "--sim-speed", "400", "--state-dir", state(), "--set",
                     "learn.trials=2", "learn.max_iterations=100", "serve.duration_s=4"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(15)), 0) << slurp(dir_ / "stderr");
  EXPECT_NE(slurp(dir_ / "stderr").find("learning session 1: 2 trials"), std::string::npos);
  pid =
      spawn({"serve", "--sim-speed", "100", "--state-dir", state(), "--set", "serve.duration_s=1"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(10)), 0) << slurp(dir_ / "stderr");
  std::string log = slurp(dir_ / "stderr");
  EXPECT_NE(log.find("resuming with the Q and network of"), std::string::npos) << log;
  // The gate tests what was saved, as at a session's end: the network if it passed, LQR if not.
  ASSERT_NE(log.find("gate: tabular"), std::string::npos) << log;
  const bool failed =
      log.find("network is not switched to; lqr holds the ball") != std::string::npos;
  EXPECT_NE(log.find(failed ? "entering lqr" : "entering network"), std::string::npos) << log;
  EXPECT_EQ(log.find("learning session 2"), std::string::npos) << log;
  pid = spawn({"serve", "--sim-speed", "100", "--state-dir", state(), "--set", "serve.resume=false",
               "serve.duration_s=1"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(10)), 0) << slurp(dir_ / "stderr");
  log = slurp(dir_ / "stderr");
  EXPECT_EQ(log.find("resuming"), std::string::npos) << log;
  EXPECT_NE(log.find("learning session 2: 20 trials"), std::string::npos) << log;
}

TEST_F(Serve, WithoutThePrivilegeItWarnsOnceAndRunsOnSchedOther) {
  if (geteuid() != 0 || !fs::exists("/usr/bin/setpriv")) {
    GTEST_SKIP() << "needs root to drop to an unprivileged user with setpriv";
  }
  const std::string as_nobody = "/usr/bin/setpriv --reuid=nobody --regid=nogroup --clear-groups ";
  // NOLINTNEXTLINE(cert-env33-c): probing whether the unprivileged user can run the binary here
  if (std::system((as_nobody + "test -x " + qbeam::test::qbeamd_path()).c_str()) != 0) {
    GTEST_SKIP() << "the build tree is not reachable by user nobody";
  }
  const fs::path state_dir = dir_ / "unprivileged";
  fs::create_directories(state_dir);
  fs::permissions(state_dir, fs::perms::all);
  const std::string command = as_nobody + qbeam::test::qbeamd_path() +
                              " serve --sim-speed 100 --state-dir " + state_dir.string() +
                              " --set serve.duration_s=1 2>" + (dir_ / "stderr").string();
  const int raw = std::system(command.c_str());  // NOLINT(cert-env33-c): the binary under test
  ASSERT_TRUE(WIFEXITED(raw));
  EXPECT_EQ(WEXITSTATUS(raw), 0);
  const std::string log = slurp(dir_ / "stderr");
  const auto count = [&](const std::string& text) {
    int n = 0;
    for (auto at = log.find(text); at != std::string::npos; at = log.find(text, at + 1)) {
      ++n;
    }
    return n;
  };
  EXPECT_EQ(count("no SCHED_FIFO for the control thread"), 1) << log;
  EXPECT_EQ(count("running it on SCHED_OTHER"), 1) << log;
  EXPECT_NE(log.find("SCHED_OTHER; state in"), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(state_dir / "q.json"));
}

TEST_F(Serve, TheModelRefinementSeesEverySampleTheLearnerUpdatedWith) {
  // learn.model: housekeeping rebuilds (s, a, R, s') from the telemetry, runs value iteration and
  // hands the refined Q back. It must have rebuilt exactly the learner's updates.
  const pid_t pid = spawn({"serve", "--preset", "fine", "--sim-speed", "200", "--state-dir",
                           state(), "--set", "learn.trials=5", "serve.duration_s=6"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(20)), 0) << slurp(dir_ / "stderr");
  const std::string log = slurp(dir_ / "stderr");
  const auto at = log.find("model: value iteration on ");
  ASSERT_NE(at, std::string::npos) << log;
  const long samples = std::stol(log.substr(at + 26));
  std::istringstream index(slurp(dir_ / "state" / "trials" / "index.csv"));
  std::string line;
  std::getline(index, line);
  long iterations = 0;
  while (std::getline(index, line)) {
    std::stringstream fields(line);
    std::string cell;
    for (int k = 0; k < 4; ++k) {
      std::getline(fields, cell, ',');
    }
    iterations += std::stol(cell);
  }
  EXPECT_EQ(samples, iterations);
  EXPECT_GT(samples, 100);
  const auto q = nlohmann::json::parse(slurp(dir_ / "state" / "q.json"));
  long visits = 0;
  for (const auto& row : q.at("visits")) {
    for (const auto& v : row) {
      visits += v.get<long>();
    }
  }
  EXPECT_EQ(visits, iterations);
}

TEST_F(Serve, ABadConfigUnderSystemdIsAnErrorLineAndExitTwo) {
  // Exit 2 is what RestartPreventExitStatus= keeps from restarting; the line is at error priority.
  const pid_t pid = spawn({"serve", "--state-dir", state(), "--set", "serve.rt_priority=100"},
                          {"JOURNAL_STREAM=8:12345"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(10)), 2);
  const std::string log = slurp(dir_ / "stderr");
  EXPECT_EQ(log.rfind("<3>error: ", 0), 0U) << log;
  EXPECT_NE(log.find("serve.rt_priority"), std::string::npos) << log;
}

TEST_F(Serve, LogLinesCarryJournalPrioritiesUnderSystemd) {
  const pid_t pid =
      spawn({"serve", "--sim-speed", "100", "--state-dir", state(), "--set", "serve.duration_s=1"},
            {"JOURNAL_STREAM=8:12345"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(10)), 0);
  std::istringstream log(slurp(dir_ / "stderr"));
  std::string line;
  int lines = 0;
  while (std::getline(log, line)) {
    ++lines;
    EXPECT_TRUE(line.rfind("<6>", 0) == 0 || line.rfind("<4>", 0) == 0 || line.rfind("<3>", 0) == 0)
        << line;
  }
  EXPECT_GE(lines, 2);
}

TEST_F(Serve, BadConfigIsOneLineNamingTheKeyAndExitTwo) {
  std::ofstream(dir_ / "bad.json") << R"({"preset": "paper", "serve.rt_priority": 120})";
  pid_t pid = spawn({"serve", "--config", (dir_ / "bad.json").string(), "--state-dir", state()});
  EXPECT_EQ(wait_exit(pid, std::chrono::seconds(5)), 2);
  EXPECT_EQ(slurp(dir_ / "stderr"),
            "qbeamd: error: config: serve.rt_priority: 120 is outside [1, 99]\n");
  std::ofstream(dir_ / "unknown.json") << R"({"learn.nope": 1})";
  pid = spawn({"serve", "--config", (dir_ / "unknown.json").string()});
  EXPECT_EQ(wait_exit(pid, std::chrono::seconds(5)), 2);
  EXPECT_EQ(slurp(dir_ / "stderr"), "qbeamd: error: config: unknown key 'learn.nope'\n");
  pid = spawn({"serve", "--set", "serve.sim_speed=0"});
  EXPECT_EQ(wait_exit(pid, std::chrono::seconds(5)), 2);
  EXPECT_NE(slurp(dir_ / "stderr").find("serve.sim_speed"), std::string::npos);
}

// READY=1, a STATUS= line naming the mode and STOPPING=1, whatever mode the daemon starts in.
TEST_F(Serve, TellsSystemdReadyStatusAndStoppingInEveryStartMode) {
  for (const std::string mode : {"learn", "idle", "pid", "lqr", "manual"}) {
    const std::string socket_path = (dir_ / ("notify-" + mode)).string();
    const int fd = bind_notify_socket(socket_path, 100000);
    ASSERT_GE(fd, 0);
    const pid_t pid = spawn({"serve", "--sim-speed", "50", "--state-dir", state() + "-" + mode,
                             "--set", "serve.start_mode=" + mode},
                            {"NOTIFY_SOCKET=" + socket_path});
    std::string messages;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(1500);
    bool stopped = false;
    while (std::chrono::steady_clock::now() < deadline || !stopped) {
      char buffer[512];  // NOLINT(cppcoreguidelines-avoid-c-arrays)
      const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
      if (n > 0) {
        messages.append(buffer, static_cast<std::size_t>(n)).append("\n");
      }
      if (!stopped && std::chrono::steady_clock::now() >= deadline) {
        kill(pid, SIGTERM);
        stopped = true;
        for (int i = 0; i < 20; ++i) {  // collect STOPPING=1
          const ssize_t m = recv(fd, buffer, sizeof buffer, 0);
          if (m > 0) {
            messages.append(buffer, static_cast<std::size_t>(m)).append("\n");
          }
        }
      }
    }
    EXPECT_EQ(wait_exit(pid, std::chrono::seconds(5)), 0) << mode;
    close(fd);
    EXPECT_NE(messages.find("READY=1"), std::string::npos) << mode << ": " << messages;
    EXPECT_NE(messages.find("STATUS=mode " + mode), std::string::npos) << mode << ": " << messages;
    EXPECT_NE(messages.find("STOPPING=1"), std::string::npos) << mode << ": " << messages;
    EXPECT_LT(messages.find("READY=1"), messages.find("STOPPING=1")) << mode;
  }
}

/// Every file of a state directory loads: JSON parses with the right format, CSVs are whole lines.
void expect_state_loads(const fs::path& state, int kill) {
  for (const char* name : {"q.json", "network.json", "trials/sessions.json"}) {
    const fs::path file = state / name;
    if (fs::exists(file)) {
      nlohmann::json j;
      ASSERT_NO_THROW(j = nlohmann::json::parse(slurp(file))) << name << " after kill " << kill;
      EXPECT_TRUE(j.contains("format")) << name << " after kill " << kill;
    }
  }
  if (fs::exists(state / "trials" / "index.csv")) {
    // The index keeps every trial's row; of the logs only the newest serve.trial_logs_keep (3000)
    // stay, so a row may name a pruned log, but only one older than every log still there.
    std::string oldest_log;
    std::size_t logs = 0;
    for (const auto& entry : fs::directory_iterator(state / "trials")) {
      const std::string name = entry.path().filename().string();
      if (name.size() == 15 && name.ends_with(".csv") && name != "index.csv") {
        oldest_log = logs++ == 0 ? name : std::min(oldest_log, name);
      }
    }
    // A new log is written before the oldest is pruned, so a kill between the two leaves one
    // over; the next trial's prune takes it.
    EXPECT_LE(logs, 3001U) << "kill " << kill;
    std::istringstream index(slurp(state / "trials" / "index.csv"));
    std::string line;
    std::getline(index, line);
    ASSERT_EQ(line, "file,session,trial,iterations,ended,return,start_cm") << "kill " << kill;
    while (std::getline(index, line)) {
      ASSERT_EQ(std::count(line.begin(), line.end(), ','), 6) << line << ", kill " << kill;
      const std::string name = line.substr(0, line.find(','));
      const fs::path csv = state / "trials" / name;
      if (!fs::exists(csv)) {
        ASSERT_LT(name, oldest_log) << csv << " is missing but not pruned, kill " << kill;
        continue;
      }
      const std::string rows = slurp(csv);
      ASSERT_EQ(rows.rfind("iteration,t_s,", 0), 0U) << csv;
      ASSERT_EQ(rows.back(), '\n') << csv;
      // A header, the first observation, one row per iteration: nothing of the trial lost.
      std::stringstream fields(line);
      std::string cell;
      std::vector<std::string> cells;
      while (std::getline(fields, cell, ',')) {
        cells.push_back(cell);
      }
      ASSERT_EQ(std::count(rows.begin(), rows.end(), '\n'), std::stol(cells[3]) + 2) << csv;
    }
  }
}

TEST_F(Serve, SigkillAtRandomInstantsNeverLeavesATornFile) {
  // Short trials at high speed, a session after a session: trial logs, the index, Q and the
  // network are rewritten many times a second; SIGKILL lands anywhere in that.
  std::mt19937 rng(20261213);  // fixed: the same instants every run
  std::uniform_int_distribution<int> delay_ms(150, 900);
  for (int kill_n = 0; kill_n < 50; ++kill_n) {
    const pid_t pid = spawn({"serve", "--state-dir", state(), "--sim-speed", "1000", "--set",
                             "learn.trials=8", "--set", "learn.max_iterations=15", "--set",
                             "serve.after_learning=learn", "--set", "serve.lock_memory=false"});
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(rng)));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    expect_state_loads(dir_ / "state", kill_n);
    if (HasFatalFailure()) {
      return;
    }
  }
  // And the daemon starts on what is there, loading it.
  const pid_t pid = spawn({"serve", "--state-dir", state(), "--set", "serve.start_mode=idle",
                           "--set", "serve.duration_s=1"});
  ASSERT_EQ(wait_exit(pid, std::chrono::seconds(10)), 0) << slurp(dir_ / "stderr");
  const std::string log = slurp(dir_ / "stderr");
  EXPECT_NE(log.find("loaded Q from"), std::string::npos) << log;
  EXPECT_EQ(log.find("moved to"), std::string::npos) << log;
  int trials = 0;
  std::istringstream index(slurp(dir_ / "state" / "trials" / "index.csv"));
  std::string line;
  while (std::getline(index, line)) {
    ++trials;
  }
  std::cout << "[          ] 50 kills; " << trials - 1 << " trial logs survive, all whole\n";
  // Enough trials ended between kills that the kills landed among writes: more than one a kill in
  // release; the sanitized daemon starts and learns several times slower (17 logs under clang's
  // ASan, 2026-12-20), and each kill still lands while Q and the index are rewritten.
#if defined(QBEAM_ASAN) || defined(QBEAM_TSAN)
  EXPECT_GT(trials, 10);
#else
  EXPECT_GT(trials, 50);
#endif
  for (const auto& entry : fs::directory_iterator(dir_ / "state")) {
    EXPECT_EQ(entry.path().string().find(".tmp."), std::string::npos)
        << "left over: " << entry.path();
  }
}

TEST_F(Serve, WatchdogPingsAtHalfTheIntervalAndStopWhileTheLoopStalls) {
  const std::string socket_path = (dir_ / "notify").string();
  const int fd = bind_notify_socket(socket_path, 50000);
  ASSERT_GE(fd, 0);
  // WatchdogSec=1s; the loop (1 ms periods) stalls 2 s after its first period, for 3 s.
  const pid_t pid = spawn({"serve", "--state-dir", state(), "--set", "learn.period_s=0.001",
                           "--set", "serve.start_mode=pid", "--set", "serve.sim_stall_after_s=2",
                           "--set", "serve.sim_stall_s=3"},
                          {"NOTIFY_SOCKET=" + socket_path, "WATCHDOG_USEC=1000000"});
  test::TimingJudge timing(0.15);  // a ping's gap is judged to 0.2 s
  const auto start = std::chrono::steady_clock::now();
  std::vector<double> pings_s;
  while (std::chrono::steady_clock::now() - start < std::chrono::seconds(8)) {
    char buffer[512];  // NOLINT(cppcoreguidelines-avoid-c-arrays)
    const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
    if (n > 0 &&
        std::string(buffer, static_cast<std::size_t>(n)).find("WATCHDOG=1") != std::string::npos) {
      pings_s.push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    }
  }
  kill(pid, SIGTERM);
  EXPECT_EQ(wait_exit(pid, std::chrono::seconds(5)), 0);
  close(fd);
  ASSERT_GE(pings_s.size(), 6U);
  // Half the interval while healthy; one long silence (the stall); pings again after it.
  double longest = 0;
  std::size_t longest_at = 0;
  for (std::size_t i = 1; i < pings_s.size(); ++i) {
    const double gap = pings_s[i] - pings_s[i - 1];
    if (gap > longest) {
      longest = gap;
      longest_at = i;
    }
  }
  EXPECT_GT(longest, 2.0) << "the pings went on while the loop stalled";
  timing.expect(longest < 4.5, "pings again within 1.5 s of the 3 s stall's end (longest gap " +
                                   std::to_string(longest) + " s)");
  for (std::size_t i = 1; i < pings_s.size(); ++i) {
    if (i != longest_at) {
      const double gap = pings_s[i] - pings_s[i - 1];
      timing.expect(std::abs(gap - 0.5) <= 0.2, "ping " + std::to_string(i) +
                                                    " 0.5 +/- 0.2 s after the one before (" +
                                                    std::to_string(gap) + " s)");
    }
  }
  EXPECT_GE(longest_at, 2U) << "pings before the stall";
  EXPECT_GE(pings_s.size() - longest_at, 2U) << "pings after the stall";
  QBEAM_TIMING_VERDICT(timing);
}

}  // namespace
}  // namespace qbeam
