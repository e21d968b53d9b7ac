#pragma once
// The real qbeamd with its API on an ephemeral loopback port, and an httplib client for it: the
// fixture of the tests that drive the daemon over HTTP.

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <array>
#include <chrono>
#include <csignal>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "support/daemon_process.hpp"
#include "support/loopback.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::test {

/// Every visit count of a Q document (GET /api/v1/q): one per learning update.
inline long total_visits(const nlohmann::json& q) {
  long sum = 0;
  for (const auto& row : q.at("visits")) {
    for (const auto& v : row) {
      sum += v.get<long>();
    }
  }
  return sum;
}

class ApiTest : public TempDirTest {
 protected:
  /// Starts the daemon idle (no learning at start), each session one round of its trials
  /// (learn.until=trials, so a test's short session ends with the gate's verdict on it), with
  /// `args` on top.
  void start(std::vector<std::string> args = {}, const std::vector<std::string>& env = {}) {
    // A request the daemon answers before reading its whole body ends in a closed socket.
    std::signal(SIGPIPE, SIG_IGN);
    std::vector<std::string> all{"serve",
                                 "--http",
                                 "127.0.0.1:0",
                                 "--state-dir",
                                 (dir_ / "state").string(),
                                 "--set",
                                 "serve.start_mode=idle",
                                 "--set",
                                 "learn.until=trials"};
    all.insert(all.end(), args.begin(), args.end());
    daemon_.start(all, dir_ / "stderr", env);
    const auto port = daemon_.wait_for_port();
    ASSERT_TRUE(port.has_value()) << daemon_.log();
    port_ = *port;
  }

  /// A failed test shows what the daemon said (a sanitizer's report, a refusal, a crash). The
  /// daemon stops before its state directory is removed: a session a test left running writes
  /// into it until then.
  void TearDown() override {
    daemon_.stop();
    if (HasFailure()) {
      std::cerr << "--- qbeamd's log ---\n" << daemon_.log() << "--- end of qbeamd's log ---\n";
    }
    TempDirTest::TearDown();
  }

  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(20, 0);
    return c;
  }

  nlohmann::json get_json(const std::string& path) {
    auto res = client().Get(path);
    EXPECT_TRUE(res) << path;
    if (!res) {
      return nullptr;
    }
    EXPECT_EQ(res->status, 200) << path << ": " << res->body;
    return nlohmann::json::parse(res->body);
  }

  httplib::Result send(const std::string& method, const std::string& path,
                       const nlohmann::json& body, const httplib::Headers& headers = {}) {
    auto c = client();
    const std::string text = body.is_null() ? std::string() : body.dump();
    if (method == "POST") {
      return c.Post(path, headers, text, "application/json");
    }
    if (method == "PUT") {
      return c.Put(path, headers, text, "application/json");
    }
    if (method == "PATCH") {
      return c.Patch(path, headers, text, "application/json");
    }
    return c.Delete(path, headers, text, "application/json");
  }

  /// The error body's code, checking its shape.
  static std::string error_code(const httplib::Result& res) {
    if (!res) {
      return "no response";
    }
    const nlohmann::json body = nlohmann::json::parse(res->body);
    EXPECT_TRUE(body.at("error").at("message").is_string()) << res->body;
    EXPECT_FALSE(body.at("error").at("message").get<std::string>().empty());
    return body.at("error").at("code").get<std::string>();
  }

  /// Polls status until `done` or `timeout`.
  template <class Pred>
  nlohmann::json wait_status(Pred done, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    nlohmann::json status;
    while (std::chrono::steady_clock::now() < deadline) {
      status = get_json("/api/v1/status");
      if (done(status)) {
        return status;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "status never reached the condition: " << status.dump();
    return status;
  }

  /// Sends `request` as is on a new connection; returns what comes back until the server closes
  /// or 2 s pass.
  std::string raw_request(const std::string& request) const { return exchange(port_, request); }

  DaemonProcess daemon_;
  int port_ = 0;
};

}  // namespace qbeam::test
