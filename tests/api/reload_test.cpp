// SIGHUP (systemctl reload) on the real daemon: the config file's runtime keys take effect, the
// others are named as needing a restart, a broken file changes nothing, and the daemon keeps
// running and learning.
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <nlohmann/json.hpp>

#include "support/api_fixture.hpp"

namespace qbeam {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

class Reload : public test::ApiTest {
 protected:
  void write_config(const json& file) { std::ofstream(config_) << file.dump(2); }
  /// Sends SIGHUP and waits for the log line that answers it (the `n`-th).
  std::string hup(int n) {
    ::kill(daemon_.pid(), SIGHUP);
    const auto deadline = std::chrono::steady_clock::now() + 5s;
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string log = daemon_.log();
      std::size_t at = 0;
      int seen = 0;
      std::size_t last = std::string::npos;
      while ((at = log.find("SIGHUP: ", at)) != std::string::npos) {
        ++seen;
        last = at++;
      }
      if (seen >= n) {
        return log.substr(last, log.find('\n', last) - last);
      }
      std::this_thread::sleep_for(20ms);
    }
    ADD_FAILURE() << "no answer to SIGHUP " << n << ": " << daemon_.log();
    return {};
  }
  std::filesystem::path config_ = dir_ / "qbeamd.json";
};

TEST_F(Reload, SighupAppliesTheRuntimeKeysNamesTheOthersAndKeepsRunning) {
  write_config(json{{"learn.trials", 20}, {"serve.rt_priority", 80}});
  start({"--config", config_.string()});
  EXPECT_EQ(get_json("/api/v1/config").at("values").at("learn.trials"), 20);

  write_config(
      json{{"learn.trials", 5}, {"serve.gate_fallback", "pid"}, {"serve.rt_priority", 70}});
  const std::string line = hup(1);
  EXPECT_NE(line.find("learn.trials=5"), std::string::npos) << line;
  EXPECT_NE(line.find("serve.gate_fallback=\"pid\""), std::string::npos) << line;
  EXPECT_NE(line.find("fixed while running (restart to apply): serve.rt_priority"),
            std::string::npos)
      << line;
  const json values = get_json("/api/v1/config").at("values");
  EXPECT_EQ(values.at("learn.trials"), 5);
  EXPECT_EQ(values.at("serve.gate_fallback"), "pid");
  EXPECT_EQ(values.at("serve.rt_priority"), 80);  // still what it started with

  // A file that no longer parses changes nothing; the daemon answers and learns on.
  std::ofstream(config_) << "{\"learn.trials\": ";
  const std::string broken = hup(2);
  EXPECT_NE(broken.find("the running configuration stays"), std::string::npos) << broken;
  EXPECT_EQ(get_json("/api/v1/config").at("values").at("learn.trials"), 5);
  auto res = send("POST", "/api/v1/trials", json{{"max_iterations", 20}});
  ASSERT_EQ(res->status, 202) << res->body;
  EXPECT_EQ(json::parse(res->body).at("trials"), 5);  // the reloaded default
  EXPECT_EQ(daemon_.stop(), 0) << daemon_.log();
}

}  // namespace
}  // namespace qbeam
