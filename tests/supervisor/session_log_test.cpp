// The session log: numbers carry on across restarts, a session open at a crash reads stopped,
// a corrupt record is moved aside rather than overwritten.
#include "supervisor/session_log.hpp"

#include <gtest/gtest.h>

#include <fstream>

#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;

class SessionLogTest : public test::TempDirTest {};

SessionRecord running(int trials) {
  SessionRecord r;
  r.state = SessionState::kRunning;
  r.trials = trials;
  return r;
}

TEST_F(SessionLogTest, TrialsAreRecordedAndCarryOnAcrossARestart) {
  StateStore store(dir_, 0.0);
  {
    SessionLog log(store, 0);
    log.load();
    const SessionRecord opened =
        log.open(running(2), [](const SessionRecord* last, SessionRecord& next) {
          EXPECT_EQ(last, nullptr);
          next.ordinal = 7;  // what the check completes is what is kept
        });
    EXPECT_EQ(opened.id, 1);
    EXPECT_EQ(log.last()->ordinal, 7U);
    TelemetrySample sample;
    sample.mode = Mode::kLearn;
    sample.trial = 0;
    sample.iteration = 1;
    sample.position_m = 0.2;
    log.add_samples(std::span(&sample, 1));
    EXPECT_EQ(log.csv("s0001-t0001", 0)->substr(0, 9), "iteration");
    log.record_trial(TrialSummary{0, 1, TrialEnd::kSettled, -5.0, 0.1}, 2);
    ASSERT_EQ(log.trials(0, 10).second, 1U);
    EXPECT_EQ(log.last()->ended_trials, 1);
    EXPECT_EQ(log.last()->settled_trials, 1);
    EXPECT_NE(log.csv("s0001-t0001", -1)->find("1,0.0000,20.000"), std::string::npos);
  }
  SessionLog again(store, 0);
  again.load();
  ASSERT_TRUE(again.last().has_value());
  EXPECT_EQ(again.last()->state, SessionState::kStopped);  // it was running when the log ended
  EXPECT_EQ(again.find_trial("s0001-t0001")->ended, "settled");
  EXPECT_EQ(again.open(running(1), [](const SessionRecord*, SessionRecord&) {}).id, 2);
  EXPECT_THROW(again.open(running(1), [](const SessionRecord*,
                                         SessionRecord&) { throw std::runtime_error("refused"); }),
               std::runtime_error);
  EXPECT_EQ(again.sessions().size(), 2U);  // a refused session is not appended
}

TEST_F(SessionLogTest, ATrialOnRecordCountsThoughACrashCameBeforeItsSessionsCounts) {
  // record_trial writes the trial's log and the index, then sessions.json. A crash between the
  // two leaves trials/sessions.json one trial behind: here the file from before trial 2 is put
  // back.
  StateStore store(dir_, 0.0);
  std::string before;
  {
    SessionLog log(store, 0);
    log.load();
    (void)log.open(running(3), [](const SessionRecord*, SessionRecord&) {});
    log.record_trial(TrialSummary{0, 12, TrialEnd::kSettled, -5.0, 0.1}, 3);
    before = test::slurp(dir_ / "trials" / "sessions.json");
    log.record_trial(TrialSummary{1, 40, TrialEnd::kMaxIterations, -9.0, 0.3}, 3);
    EXPECT_NE(test::slurp(dir_ / "trials" / "sessions.json"), before);
  }
  std::ofstream(dir_ / "trials" / "sessions.json", std::ios::trunc) << before;
  SessionLog again(store, 0);
  again.load();
  ASSERT_EQ(again.trials(0, 10).second, 2U);
  EXPECT_EQ(again.last()->ended_trials, 2);
  EXPECT_EQ(again.last()->settled_trials, 1);
  EXPECT_EQ(again.last()->state, SessionState::kStopped);
}

TEST_F(SessionLogTest, ACorruptSessionsFileIsMovedAside) {
  fs::create_directories(dir_ / "trials");
  {
    std::ofstream(dir_ / "trials" / "sessions.json") << R"({"sessions":[{"id":1,"state":"odd"}]})";
  }
  StateStore store(dir_, 0.0);
  SessionLog log(store, 0);
  log.load();
  EXPECT_FALSE(log.last().has_value());
  EXPECT_FALSE(fs::exists(dir_ / "trials" / "sessions.json"));
  int aside = 0;
  for (const auto& entry : fs::directory_iterator(dir_ / "trials")) {
    aside += entry.path().filename().string().starts_with("sessions.json.corrupt-") ? 1 : 0;
  }
  EXPECT_EQ(aside, 1);
}

/// Ends trial `k` (0-based) of the newest session with one sample.
void end_trial(SessionLog& log, int k) {
  TelemetrySample sample;
  sample.mode = Mode::kLearn;
  sample.trial = k;
  sample.iteration = 1;
  sample.position_m = 0.2;
  log.add_samples(std::span(&sample, 1));
  log.record_trial(TrialSummary{k, 1, TrialEnd::kSettled, -5.0, 0.1}, 6);
}

int trial_files(const fs::path& dir) {
  int n = 0;
  for (const auto& entry : fs::directory_iterator(dir / "trials")) {
    const std::string name = entry.path().filename().string();
    n += name.ends_with(".csv") && name != "index.csv" ? 1 : 0;
  }
  return n;
}

TEST_F(SessionLogTest, OnlyTheNewestTrialLogsAreKeptAcrossRestartsAndTheIndexKeepsEveryRow) {
  StateStore store(dir_, 0.0);
  {
    SessionLog log(store, 3);
    log.load();
    log.open(running(4), [](const SessionRecord*, SessionRecord&) {});
    for (int k = 0; k < 4; ++k) {
      end_trial(log, k);
    }
    EXPECT_EQ(trial_files(dir_), 3);
    EXPECT_FALSE(log.csv("s0001-t0001", -1).has_value());  // the oldest went
    EXPECT_TRUE(log.csv("s0001-t0004", -1).has_value());
  }
  // A restart counts what is on disk: two more trials leave the newest three.
  SessionLog again(store, 3);
  again.load();
  again.open(running(2), [](const SessionRecord*, SessionRecord&) {});
  end_trial(again, 0);
  end_trial(again, 1);
  EXPECT_EQ(trial_files(dir_), 3);
  EXPECT_FALSE(again.csv("s0001-t0003", -1).has_value());
  EXPECT_TRUE(again.csv("s0001-t0004", -1).has_value());
  EXPECT_TRUE(again.csv("s0002-t0002", -1).has_value());
  EXPECT_EQ(again.trials(0, 100).second, 6U);  // every trial stays listed
  // 0 keeps everything.
  SessionLog all(store, 0);
  all.load();
  all.open(running(1), [](const SessionRecord*, SessionRecord&) {});
  end_trial(all, 0);
  EXPECT_EQ(trial_files(dir_), 4);
}

}  // namespace
}  // namespace qbeam::daemon
