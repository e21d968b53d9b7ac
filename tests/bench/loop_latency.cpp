// Runs the control loop at a fixed period on a SCHED_FIFO thread and prints its wake-up latency
// (deadline → wake) like cyclictest's summary, with percentiles and compute time.
//   loop_latency [--seconds 30] [--period-us 1000] [--priority 80] [--mode pid] [--histogram]
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>

#include "control_loop.hpp"

namespace {

using qbeam::daemon::ControlLoop;
using qbeam::daemon::Mode;

struct Job {
  ControlLoop* loop;
  double period_s;
};

void* run(void* arg) {
  auto* job = static_cast<Job*>(arg);
  job->loop->run(job->period_s);
  return nullptr;
}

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
  qbeam::daemon::Command command;
  if (mode == "learn") {
    command.kind = qbeam::daemon::Command::Kind::kStartLearning;
    command.count = 1000000;
  } else {
    command.kind = qbeam::daemon::Command::Kind::kSetMode;
    command.mode = mode == "lqr" ? Mode::kLqr : (mode == "idle" ? Mode::kIdle : Mode::kPid);
  }
  (void)loop.post(command);
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    std::fprintf(stderr, "loop_latency: mlockall failed: %s\n", std::strerror(errno));
  }

  Job job{&loop, period_us * 1e-6};
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
  pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
  sched_param sp{};
  sp.sched_priority = priority;
  pthread_attr_setschedparam(&attr, &sp);
  pthread_t thread{};
  bool fifo = true;
  if (pthread_create(&thread, &attr, run, &job) != 0) {
    fifo = false;
    std::fprintf(stderr, "loop_latency: no SCHED_FIFO; running on SCHED_OTHER\n");
    pthread_create(&thread, nullptr, run, &job);
  }
  pthread_attr_destroy(&attr);
  // Drain telemetry as housekeeping would, so the ring never fills.
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    while (loop.telemetry().try_pop()) {
    }
    while (loop.trial_summaries().try_pop()) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  loop.request_stop();
  pthread_join(thread, nullptr);

  const auto s = loop.status();
  const auto latency = loop.latency();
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
