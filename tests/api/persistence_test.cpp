// When the host fails: the state directory on a small filesystem that fills during a session,
// and on a read-only one. Real filesystems (tmpfs mounted for the test, as root); the test skips
// where it may not mount.
#include <gtest/gtest.h>
#include <sys/mount.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "support/api_fixture.hpp"

namespace qbeam {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;
namespace fs = std::filesystem;

class HostFaults : public test::ApiTest {
 protected:
  /// A tmpfs of `size_kb` at dir_/state; false (the test skips) where mounting is not allowed.
  bool mount_state(int size_kb, bool read_only) {
    state_ = dir_ / "state";
    fs::create_directories(state_);
    const std::string options = "size=" + std::to_string(size_kb) + "k,mode=0755";
    if (::mount("tmpfs", state_.c_str(), "tmpfs", read_only ? MS_RDONLY : 0, options.c_str()) !=
        0) {
      skip_reason_ = std::string("cannot mount a tmpfs here: ") + std::strerror(errno);
      return false;
    }
    mounted_ = true;
    return true;
  }
  void TearDown() override {
    daemon_.stop();
    if (mounted_) {
      ::umount2(state_.c_str(), MNT_DETACH);
    }
    ApiTest::TearDown();
  }

  fs::path state_;
  bool mounted_ = false;
  std::string skip_reason_;
};

TEST_F(HostFaults, AFullDiskCostsTrialLogsNeverQOrTheNetwork) {
  // 160 KiB, 64 KiB of it kept for Q and the network: the trial logs fill the rest during a
  // session of 20 trials, then pause; Q and the network are saved at its end.
  if (!mount_state(160, false)) {
    GTEST_SKIP() << skip_reason_;
  }
  start({"--sim-speed", "300", "--set", "serve.state_reserve_kb=64"});
  auto res =
      send("POST", "/api/v1/trials",
           json{{"trials", 20}, {"max_iterations", 300}, {"settle_iterations", 5}, {"seed", 5}});
  ASSERT_EQ(res->status, 202) << res->body;
  const json done = wait_status(
      [](const json& s) {
        return s.at("learning").at("session").at("state") == "completed" &&
               s.at("controllers").at("network").get<bool>();
      },
      60s);
  const json persistence = done.at("persistence");
  EXPECT_FALSE(persistence.at("ok").get<bool>()) << persistence.dump();
  EXPECT_TRUE(persistence.at("logs_paused").get<bool>()) << persistence.dump();
  EXPECT_EQ(persistence.at("unsaved"), json::array({"trial_logs"})) << persistence.dump();
  EXPECT_NE(persistence.at("last_error").get<std::string>().find("reserve"), std::string::npos);
  std::this_thread::sleep_for(300ms);  // the network file follows the session's end
  const json q_file = json::parse(test::slurp(state_ / "q.json"));
  EXPECT_EQ(q_file.at("visits"), get_json("/api/v1/q").at("visits"));  // every update saved
  EXPECT_EQ(json::parse(test::slurp(state_ / "network.json")), get_json("/api/v1/network"));
  int logs = 0;
  for (const auto& entry : fs::directory_iterator(state_ / "trials")) {
    EXPECT_EQ(entry.path().string().find(".tmp."), std::string::npos) << entry.path();
    logs += entry.path().extension() == ".csv" && entry.path().filename() != "index.csv" ? 1 : 0;
  }
  EXPECT_GT(logs, 0);
  EXPECT_LT(logs, 20);  // paused before the session's end
  for (const auto& entry : fs::directory_iterator(state_)) {
    EXPECT_EQ(entry.path().string().find(".tmp."), std::string::npos) << entry.path();
  }
  auto metrics = client().Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("qbeam_persistence_ok 0"), std::string::npos);
}

TEST_F(HostFaults, AReadOnlyStateDirectoryIsADecisionNotALogLine) {
  if (!mount_state(64, true)) {
    GTEST_SKIP() << skip_reason_;
  }
  // Required: the daemon refuses to start, naming the directory and the error.
  test::DaemonProcess strict;
  strict.start({"serve", "--http", "off", "--state-dir", state_.string(), "--set",
                "serve.state_required=true"},
               dir_ / "strict.log");
  EXPECT_EQ(strict.wait_exit(10s), 2);
  EXPECT_NE(strict.log().find(state_.string() + " cannot be written"), std::string::npos)
      << strict.log();
  EXPECT_NE(strict.log().find("Read-only file system"), std::string::npos) << strict.log();
  // Not required: it runs and controls, but a session that would be lost is refused unless
  // the request says so.
  start();
  const json st = get_json("/api/v1/status");
  EXPECT_FALSE(st.at("persistence").at("writable").get<bool>());
  EXPECT_FALSE(st.at("persistence").at("ok").get<bool>());
  auto res = send("POST", "/api/v1/trials", json{{"trials", 1}});
  ASSERT_EQ(res->status, 409) << res->body;
  EXPECT_EQ(error_code(res), "state_unwritable");
  res =
      send("POST", "/api/v1/trials", json{{"trials", 1}, {"max_iterations", 20}, {"save", false}});
  EXPECT_EQ(res->status, 202) << res->body;
  EXPECT_EQ(send("PUT", "/api/v1/mode", json{{"mode", "pid"}, {"stop_learning", true}})->status,
            200);
}

}  // namespace
}  // namespace qbeam
