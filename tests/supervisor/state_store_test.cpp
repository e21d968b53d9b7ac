// The state directory: a failed write is recorded (what, since when, why) and cleared by the next
// good one; a file that does not load is moved aside, never overwritten.
#include "supervisor/state_store.hpp"

#include <gtest/gtest.h>

#include <fstream>

#include "qbeam/core/experiment_config.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;

class StateStoreTest : public test::TempDirTest {};

TEST_F(StateStoreTest, AFailedWriteIsRecordedUntilTheNextGoodOne) {
  StateStore store(dir_, 0.0);
  EXPECT_TRUE(store.health().ok());
  EXPECT_FALSE(store.save(dir_ / "no-such-dir" / "network.json", "{}", "network"));
  PersistenceHealth h = store.health();
  EXPECT_FALSE(h.ok());
  EXPECT_EQ(h.failures, 1U);
  EXPECT_EQ(h.unsaved, (std::set<std::string>{"network"}));
  EXPECT_NE(h.last_error.find("no-such-dir"), std::string::npos) << h.last_error;
  EXPECT_FALSE(h.failing_since.empty());
  store.save_network("{}");
  h = store.health();
  EXPECT_TRUE(h.ok());
  EXPECT_EQ(h.failures, 1U);  // counted since start
  EXPECT_TRUE(h.failing_since.empty());
}

TEST_F(StateStoreTest, QIsSavedAndLoadedAndABrokenOneMovedAside) {
  const ExperimentConfig config;
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  StateStore store(dir_, 0.0);
  EXPECT_FALSE(store.load_q(space).has_value());
  Eigen::MatrixXd q = Eigen::MatrixXd::Constant(space.states(), space.actions(), -3.5);
  Eigen::MatrixXi visits = Eigen::MatrixXi::Constant(space.states(), space.actions(), 2);
  store.save_q(q, visits);
  const auto loaded = store.load_q(space);
  ASSERT_TRUE(loaded.has_value());
  EXPECT_EQ(loaded->first, q);
  EXPECT_EQ(loaded->second, visits);
  { std::ofstream(dir_ / "q.json") << "{\"q\": [1, 2"; }
  EXPECT_FALSE(store.load_q(space).has_value());
  EXPECT_FALSE(fs::exists(dir_ / "q.json"));
  int aside = 0;
  for (const auto& entry : fs::directory_iterator(dir_)) {
    aside += entry.path().filename().string().starts_with("q.json.corrupt-") ? 1 : 0;
  }
  EXPECT_EQ(aside, 1);
}

TEST_F(StateStoreTest, TemporariesOfAnInterruptedWriteAreRemoved) {
  fs::create_directories(dir_ / "trials");
  { std::ofstream(dir_ / "q.json.tmp.123.0") << "half"; }
  { std::ofstream(dir_ / "trials" / "index.csv.tmp.9.1") << "half"; }
  { std::ofstream(dir_ / "network.json") << "{}"; }
  StateStore(dir_, 0.0).remove_temporaries();
  EXPECT_FALSE(fs::exists(dir_ / "q.json.tmp.123.0"));
  EXPECT_FALSE(fs::exists(dir_ / "trials" / "index.csv.tmp.9.1"));
  EXPECT_TRUE(fs::exists(dir_ / "network.json"));
}

}  // namespace
}  // namespace qbeam::daemon
