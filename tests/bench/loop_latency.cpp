// Runs the control loop at a fixed period on a SCHED_FIFO thread and prints its wake-up latency
// (deadline → wake) like cyclictest's summary, with percentiles and compute time.
//   loop_latency [--seconds 30] [--period-us 1000] [--priority 80] [--mode pid] [--histogram]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "loop/loop_handle.hpp"
#include "plant/sim_plant.hpp"
#include "rt/thread.hpp"

namespace {

using qbeam::daemon::ControlLoop;
using qbeam::daemon::Mode;
namespace cmd = qbeam::daemon::cmd;

}  // namespace

int main(int argc, char** argv) {
  double seconds = 30.0;
  int period_us = 1000;
  int priority = 80;
  std::string mode = "pid";
  bool histogram = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const auto next = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (arg == "--seconds") {
      seconds = std::stod(next());
    } else if (arg == "--period-us") {
      period_us = std::stoi(next());
    } else if (arg == "--priority") {
      priority = std::stoi(next());
    } else if (arg == "--mode") {
      mode = next();
    } else if (arg == "--histogram") {
      histogram = true;
    } else {
      std::fprintf(stderr, "loop_latency: unknown argument '%s'\n", arg.c_str());
      return 2;
    }
  }
  qbeam::ExperimentConfig config;
  config.learn.period_s = period_us * 1e-6;
  ControlLoop loop(config, std::make_unique<qbeam::daemon::SimPlant>(config, 1));
  qbeam::daemon::LoopHandle handle(loop);
  if (mode == "learn") {
    (void)handle.post(cmd::StartLearning{1000000});
  } else {
    (void)handle.post(
        cmd::SetMode{mode == "lqr" ? Mode::kLqr : (mode == "idle" ? Mode::kIdle : Mode::kPid)});
  }
  // As serve prepares the process: small default stacks, memory locked, the same FIFO thread.
  qbeam::rt::set_default_stack_size(std::size_t{512} * 1024);
  if (const std::string error = qbeam::rt::lock_memory(); !error.empty()) {
    std::fprintf(stderr, "loop_latency: mlockall failed: %s\n", error.c_str());
  }

  const double period_s = period_us * 1e-6;
  qbeam::rt::FifoThread thread({"qbeam-loop", "control", priority, -1, std::size_t{1024} * 1024},
                               [&loop, period_s] { loop.run(period_s); });
  const bool fifo = thread.realtime();
  if (!fifo) {
    std::fprintf(stderr, "loop_latency: %s\n", thread.warning().c_str());
  }
  // Drain telemetry as housekeeping would, so the ring never fills.
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    while (handle.pop_telemetry()) {
    }
    while (handle.pop_trial()) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  handle.request_stop();
  thread.join();

  const auto s = handle.status();
  const auto latency = handle.latency();
  const auto& w = latency.wakeup;
  if (histogram) {
    for (std::size_t b = 0; b < w.counts.size(); ++b) {
      std::printf("%06zu %06u\n", b, w.counts[b]);
    }
  }
  std::printf("T: 0 (qbeam %s) P:%d I:%d C:%8llu Min:%6lld Avg:%6.0f Max:%8lld\n", mode.c_str(),
              fifo ? priority : 0, period_us, static_cast<unsigned long long>(w.samples),
              static_cast<long long>(w.min_ns / 1000), w.mean_us(),
              static_cast<long long>(w.max_ns / 1000));
  std::printf("wakeup_us p50 %.0f p99 %.0f p99.9 %.0f max %lld overflow %llu\n", w.quantile_us(0.5),
              w.quantile_us(0.99), w.quantile_us(0.999), static_cast<long long>(w.max_ns / 1000),
              static_cast<unsigned long long>(w.overflow));
  const auto& c = latency.compute;
  std::printf("compute_us p50 %.0f p99 %.0f max %lld\n", c.quantile_us(0.5), c.quantile_us(0.99),
              static_cast<long long>(c.max_ns / 1000));
  std::printf("overruns %llu missed_periods %llu\n", static_cast<unsigned long long>(s.overruns),
              static_cast<unsigned long long>(s.missed_periods));
  return 0;
}
