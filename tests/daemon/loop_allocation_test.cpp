// Zero heap allocations in the loop's steady state, in every mode: every operator new in this
// binary is counted while the loop steps.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "control_loop.hpp"
#include "qbeam/core/experiment.hpp"

// The replacements pair malloc with free on purpose; GCC sees operator new/delete and warns.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace {
std::atomic<long> g_allocations{0};
std::atomic<long> g_frees{0};
std::atomic<bool> g_counting{false};
}  // namespace

void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
  }
  if (void* p = std::malloc(size == 0 ? 1 : size)) {
    return p;
  }
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
  if (p != nullptr && g_counting.load(std::memory_order_relaxed)) {
    g_frees.fetch_add(1, std::memory_order_relaxed);
  }
  std::free(p);
}
void operator delete(void* p, std::size_t /*size*/) noexcept { operator delete(p); }

namespace qbeam::daemon {
namespace {

Command mode(Mode m) {
  Command c;
  c.kind = Command::Kind::kSetMode;
  c.mode = m;
  return c;
}

struct Counts {
  long allocations;
  long frees;
};

Counts count_steps(ControlLoop& loop, int periods) {
  g_allocations = 0;
  g_frees = 0;
  g_counting = true;
  for (int i = 0; i < periods; ++i) {
    loop.step();
    while (loop.telemetry().try_pop()) {
    }
    while (loop.trial_summaries().try_pop()) {
    }
  }
  g_counting = false;
  return Counts{g_allocations.load(), g_frees.load()};
}

void install(ControlLoop& loop) {
  Eigen::MatrixXd q;
  Eigen::MatrixXi visits;
  std::uint64_t version = 0;
  loop.copy_q(q, visits, version);
  const TabularPolicy policy = extract_policy(loop.space(), q, visits);
  FitReport report;
  Mlp net = fit_policy_network(loop.config(), loop.space(), policy, visits, report);
  Command t;
  t.kind = Command::Kind::kInstallTabular;
  t.tabular = new TabularController(loop.space(), policy);  // NOLINT: ownership handed over
  Command n;
  n.kind = Command::Kind::kInstallNetwork;
  n.network =
      new NetworkController(std::move(net), loop.config().learn.action_limit_rad);  // NOLINT
  ASSERT_TRUE(loop.post(t));
  ASSERT_TRUE(loop.post(n));
  loop.step();
}

class LoopAllocation : public ::testing::TestWithParam<const char*> {};

TEST_P(LoopAllocation, NoneInAnyModeOverThousandsOfPeriods) {
  ExperimentConfig config;
  ASSERT_FALSE(apply_preset(config, GetParam()));
  ControlLoop loop(config, std::make_unique<SimPlant>(config, 7));
  // Learning: a whole session of trials, trial ends and Q publication included.
  Command start;
  start.kind = Command::Kind::kStartLearning;
  start.count = 5;
  ASSERT_TRUE(loop.post(start));
  loop.step();
  const Counts learning = count_steps(loop, 3000);
  EXPECT_EQ(learning.allocations, 0);
  EXPECT_EQ(learning.frees, 0);
  EXPECT_GT(loop.status().q_updates, 1000U);
  install(loop);
  for (const Mode m : {Mode::kIdle, Mode::kTabular, Mode::kNetwork, Mode::kPid, Mode::kLqr,
                       Mode::kManual, Mode::kSafe}) {
    ASSERT_TRUE(loop.post(mode(m)));
    loop.step();
    const Counts counts = count_steps(loop, 2000);
    EXPECT_EQ(counts.allocations, 0) << kModeNames[static_cast<std::size_t>(m)];
    EXPECT_EQ(counts.frees, 0) << kModeNames[static_cast<std::size_t>(m)];
    EXPECT_EQ(loop.status().mode, m);
  }
}

INSTANTIATE_TEST_SUITE_P(Presets, LoopAllocation, ::testing::Values("paper", "fine"));

TEST(LoopAllocationCounter, SeesAnAllocation) {
  g_allocations = 0;
  g_counting = true;
  static int* volatile sink = nullptr;
  sink = new int(1);  // NOLINT(cppcoreguidelines-owning-memory)
  delete sink;        // NOLINT(cppcoreguidelines-owning-memory)
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 1);
  EXPECT_EQ(g_frees.load(), 1);
}

}  // namespace
}  // namespace qbeam::daemon
