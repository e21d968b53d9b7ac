// The Supervisor and the API backend with the loop on its own thread, housekeeping on another and
// several "server" threads calling the backend at once: the locking the REST API relies on, under
// ThreadSanitizer in the test command.
#include "supervisor/supervisor.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <ctime>
#include <stdexcept>
#include <thread>

#include "api_backend/backend.hpp"
#include "plant/sim_plant.hpp"
#include "qbeam/api/metrics_writer.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

std::int64_t now_ns() { return monotonic_ns(); }

class SupervisorTest : public test::TempDirTest {};

/// The daemon's threads in-process, on the paper preset and a simulated plant seeded `seed`: the
/// loop at 1 kHz on its thread and housekeeping ticking every `tick`.
class InProcess {
 public:
  InProcess(const std::filesystem::path& state_dir, int seed, std::chrono::milliseconds tick)
      : config_(make_config(state_dir)),
        loop_(config_.experiment, std::make_unique<SimPlant>(config_.experiment, seed)),
        handle_(loop_),
        supervisor_(handle_, config_),
        backend_(supervisor_),
        rt_([this] { loop_.run(kWallPeriod_s); }),
        housekeeping_([this, tick] {
          while (!stop_.load()) {
            supervisor_.tick(now_ns(), kWallPeriod_s);
            std::this_thread::sleep_for(tick);
          }
        }) {}
  InProcess(const InProcess&) = delete;
  InProcess& operator=(const InProcess&) = delete;
  InProcess(InProcess&&) = delete;
  InProcess& operator=(InProcess&&) = delete;
  ~InProcess() { stop(); }
  /// Housekeeping, then the supervisor, then the loop, as serve stops them.
  void stop() {
    if (stop_.exchange(true)) {
      return;
    }
    housekeeping_.join();
    supervisor_.shut_down();
    handle_.request_stop();
    rt_.join();
  }
  LoopHandle& loop() { return handle_; }
  ApiBackend& supervisor() { return backend_; }

 private:
  static constexpr double kWallPeriod_s = 0.001;
  static ServeConfig make_config(const std::filesystem::path& state_dir) {
    ServeConfig config;
    if (apply_preset(config.experiment, "paper")) {
      throw std::runtime_error("the paper preset does not apply");
    }
    config.state_dir = state_dir.string();
    std::filesystem::create_directories(state_dir);
    return config;
  }

  ServeConfig config_;
  ControlLoop loop_;
  LoopHandle handle_;
  Supervisor supervisor_;
  ApiBackend backend_;
  std::atomic<bool> stop_{false};
  std::thread rt_;
  std::thread housekeeping_;
};

TEST_F(SupervisorTest, ServerThreadsHousekeepingAndTheLoopTogether) {
  InProcess daemon(dir_ / "state", 5, 5ms);
  LoopHandle& loop = daemon.loop();
  ApiBackend& supervisor = daemon.supervisor();
  std::atomic<bool> stop{false};
  // Readers, as the server's pool would be.
  std::atomic<long> reads{0};
  std::atomic<long> gaps{0};
  std::vector<std::thread> readers;
  readers.reserve(3);
  for (int r = 0; r < 3; ++r) {
    readers.emplace_back([&, r] {
      std::uint64_t after = supervisor.newest_sequence();
      while (!stop.load()) {
        if (r == 0) {
          for (const auto& e : supervisor.telemetry(after, 500, 20ms)) {
            gaps += e.sequence == after + 1 ? 0 : 1;
            after = e.sequence;
          }
        } else {
          (void)supervisor.status();
          (void)supervisor.q();
          (void)supervisor.policy();
          (void)supervisor.trials(0, 100);
          (void)supervisor.config();
          api::MetricsWriter metrics;
          supervisor.write_metrics(metrics);
        }
        ++reads;
      }
    });
  }
  // A client driving a session, then modes. An exception here must not leave the threads
  // joinable (that aborts the process without saying what was thrown).
  try {
    const json session = supervisor.start_trials(json{{"trials", 2}, {"max_iterations", 40}});
    EXPECT_EQ(session.at("state"), "running");
    EXPECT_THROW(supervisor.start_trials(json::object()), api::ApiError);
    const auto deadline = std::chrono::steady_clock::now() + 20s;
    json status;
    while (std::chrono::steady_clock::now() < deadline) {
      status = supervisor.status();
      if (status.at("learning").at("session").at("state") == "completed" &&
          status.at("controllers").at("network").get<bool>()) {
        break;
      }
      std::this_thread::sleep_for(10ms);
    }
    EXPECT_EQ(status.at("learning").at("session").at("state"), "completed") << status.dump();
    EXPECT_EQ(supervisor.trials(0, 10).at("total"), 2);
    EXPECT_EQ(supervisor.set_mode(json{{"mode", "pid"}, {"setpoint_cm", 22.0}}).at("mode"), "pid");
    EXPECT_EQ(supervisor.estop().at("mode"), "safe");
    EXPECT_THROW(supervisor.set_mode(json{{"mode", "lqr"}}), api::ApiError);
    EXPECT_EQ(supervisor.reset_fault().at("mode"), "idle");
    const json network = supervisor.network();
    EXPECT_EQ(supervisor.put_network(network).at("installed"), true);
    EXPECT_EQ(supervisor.network(), network);
  } catch (const std::exception& e) {
    ADD_FAILURE() << e.what();
  }
  stop = true;
  for (auto& t : readers) {
    t.join();
  }
  daemon.stop();
  EXPECT_GT(reads.load(), 10);
  EXPECT_EQ(gaps.load(), 0);
  EXPECT_EQ(loop.status().telemetry_drops, 0U);
}

// The session reads "completed" only once the after-learning mode is queued, so a mode a client
// sets the moment it sees "completed" is the one that holds (it used to be overridden a period
// later when housekeeping's queued switch landed after it).
TEST_F(SupervisorTest, AModeSetTheMomentASessionCompletesIsTheOneThatHolds) {
  InProcess daemon(dir_ / "state", 7, 1ms);
  LoopHandle& loop = daemon.loop();
  ApiBackend& supervisor = daemon.supervisor();
  int held = 0;
  constexpr int kSessions = 20;
  for (int i = 0; i < kSessions; ++i) {
    try {
      supervisor.start_trials(json{{"trials", 1}, {"max_iterations", 10}});
      const auto deadline = std::chrono::steady_clock::now() + 10s;
      while (std::chrono::steady_clock::now() < deadline &&
             supervisor.status().at("learning").at("session").at("state") != "completed") {
      }
      supervisor.set_mode(json{{"mode", "pid"}, {"setpoint_cm", 20.0}});
      std::this_thread::sleep_for(30ms);
      held += loop.status().mode == Mode::kPid ? 1 : 0;
      supervisor.set_mode(json{{"mode", "idle"}});
    } catch (const std::exception& e) {
      ADD_FAILURE() << "session " << i << ": " << e.what();
    }
  }
  daemon.stop();
  EXPECT_EQ(held, kSessions);
}

}  // namespace
}  // namespace qbeam::daemon
