// The e-stop path of the daemon users run: `qbeamd serve` on the Firmata plant, driving the fake
// Uno on a pseudo-terminal. Each round tilts the beam (manual ±5°), then sends POST /api/v1/estop
// exactly as `curl -s -X POST $API/estop` does (no body), and times request sent → the board
// receives the level servo command, and request sent → the answer. Target: within one period +
// 10 ms at the 99th percentile.
//   estop_latency --period-s 0.3192 --requests 200

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <thread>
#include <vector>

// Eigen (behind the fake's plant model) before the socket helpers' system headers.
#include "support/fake_arduino.hpp"
// (keep this order)
#include "support/daemon_process.hpp"
#include "support/loopback.hpp"

namespace {

using Clock = std::chrono::steady_clock;

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch())
      .count();
}

/// One HTTP/1.1 request on a new connection (Connection: close); the reply's status code.
int http(int port, const std::string& method, const std::string& path, const std::string& body) {
  std::string request =
      method + " " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n";
  if (!body.empty()) {
    request +=
        "Content-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
  }
  const std::string reply = qbeam::test::exchange(port, request + "\r\n" + body);
  return reply.size() > 12 && reply.rfind("HTTP/1.1 ", 0) == 0 ? std::atoi(reply.c_str() + 9) : 0;
}

bool wait_until(const std::function<bool()>& done, std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  while (!done()) {
    if (Clock::now() > deadline) {
      return false;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  return true;
}

double quantile_ms(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

}  // namespace

int main(int argc, char** argv) {
  double period_s = 0.3192;
  int requests = 200;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--period-s") {
      period_s = std::atof(argv[i + 1]);
    } else if (flag == "--requests") {
      requests = std::atoi(argv[i + 1]);
    } else {
      std::fprintf(stderr, "estop_latency: unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  const auto dir =
      std::filesystem::temp_directory_path() / ("qbeam_estop_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  qbeam::test::FakeArduino board(qbeam::test::FakeArduino::Options{});
  board.link_at(dir / "arduino");
  qbeam::test::DaemonProcess daemon;
  daemon.start(
      {"serve", "--plant", "firmata", "--serial", (dir / "arduino").string(), "--http",
       "127.0.0.1:0", "--state-dir", (dir / "state").string(), "--set", "serve.start_mode=idle",
       "--set", "learn.period_s=" + std::to_string(period_s), "--set", "rig.banner_timeout_s=1"},
      dir / "qbeamd.log");
  const auto port = daemon.wait_for_port();
  if (!port) {
    std::fprintf(stderr, "qbeamd did not start:\n%s\n", daemon.log().c_str());
    return 1;
  }
  std::vector<double> level_ms;
  std::vector<double> reply_ms;
  const auto round_timeout = std::chrono::milliseconds(static_cast<int>(4000 * period_s) + 2000);
  std::uint64_t rng = 42;  // fixed: the same phases every run
  for (int r = 0; r < requests; ++r) {
    const std::string tilt = r % 2 == 0 ? "5" : "-5";
    if (!wait_until(
            [&] {
              return http(*port, "PUT", "/api/v1/mode",
                          R"({"mode": "manual", "angle_deg": )" + tilt + "}") == 200;
            },
            round_timeout) ||
        !wait_until([&] { return std::abs(board.servo_deg() - 90.0) > 1.0; }, round_timeout)) {
      std::fprintf(stderr, "round %d: the beam did not tilt\n%s\n", r, daemon.log().c_str());
      return 1;
    }
    // A request arrives at any phase of the period, not just after the one that tilted the beam.
    rng = rng * 6364136223846793005ULL + 1442695040888963407ULL;
    const double phase = static_cast<double>(rng >> 11U) / 9007199254740992.0;  // [0, 1)
    std::this_thread::sleep_for(std::chrono::duration<double>(phase * period_s));
    const std::int64_t sent = now_ns();
    const int status = http(*port, "POST", "/api/v1/estop", "");
    const std::int64_t answered = now_ns();
    if (status != 200 ||
        !wait_until([&] { return std::abs(board.servo_deg() - 90.0) < 0.2; }, round_timeout)) {
      std::fprintf(stderr, "round %d: e-stop answered %d and the beam %s level\n", r, status,
                   std::abs(board.servo_deg() - 90.0) < 0.2 ? "is" : "is not");
      return 1;
    }
    level_ms.push_back(static_cast<double>(board.servo_written_ns() - sent) / 1e6);
    reply_ms.push_back(static_cast<double>(answered - sent) / 1e6);
    if (http(*port, "POST", "/api/v1/fault/reset", "") != 200) {
      std::fprintf(stderr, "round %d: the reset was refused\n", r);
      return 1;
    }
  }
  daemon.stop();
  std::filesystem::remove_all(dir);
  const double target_ms = period_s * 1e3 + 10.0;
  std::printf(
      "| period | requests | request → level at the board p50 / p99 / max (ms) | "
      "request → answer p50 / p99 (ms) | target p99 |\n|---|---|---|---|---|\n");
  std::printf("| %.4f s | %d | %.1f / %.1f / %.1f | %.1f / %.1f | ≤ %.1f ms: %s |\n", period_s,
              requests, quantile_ms(level_ms, 0.5), quantile_ms(level_ms, 0.99),
              quantile_ms(level_ms, 1.0), quantile_ms(reply_ms, 0.5), quantile_ms(reply_ms, 0.99),
              target_ms, quantile_ms(level_ms, 0.99) <= target_ms ? "met" : "missed");
  return 0;
}
