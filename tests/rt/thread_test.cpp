// The FIFO thread: its body runs once, on a thread of its own with the name asked for, and the
// fallback to SCHED_OTHER is reported, not hidden.
#include "rt/thread.hpp"

#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>

#include <array>
#include <atomic>
#include <string>
#include <thread>

namespace qbeam::rt {
namespace {

TEST(FifoThread, RunsItsBodyOnceOnANamedThreadAndSaysWhichPolicyItGot) {
  std::atomic<int> runs{0};
  std::array<char, 16> name{};
  int policy = -1;
  std::thread::id body_thread;
  {
    FifoThread thread({"qbeam-test", "test", 10, -1, std::size_t{1024} * 1024}, [&] {
      ++runs;
      pthread_getname_np(pthread_self(), name.data(), name.size());
      sched_param sp{};
      pthread_getschedparam(pthread_self(), &policy, &sp);
      body_thread = std::this_thread::get_id();
    });
    thread.join();
    thread.join();  // a second join is harmless
    EXPECT_EQ(std::string(name.data()), "qbeam-test");
    EXPECT_EQ(policy, thread.realtime() ? SCHED_FIFO : SCHED_OTHER);
    EXPECT_EQ(thread.warning().empty(), thread.realtime());
  }
  EXPECT_EQ(runs.load(), 1);
  EXPECT_NE(body_thread, std::this_thread::get_id());
}

TEST(FifoThread, PriorityZeroIsSchedOtherAsAskedWithNoWarning) {
  int policy = -1;
  FifoThread thread({"qbeam-other", "test", 0, -1, std::size_t{1024} * 1024}, [&] {
    sched_param sp{};
    pthread_getschedparam(pthread_self(), &policy, &sp);
  });
  thread.join();
  EXPECT_EQ(policy, SCHED_OTHER);
  EXPECT_FALSE(thread.realtime());
  EXPECT_EQ(thread.warning(), "");
}

TEST(FifoThread, ALongNameIsCutToTheKernelsLimit) {
  std::array<char, 16> name{};
  FifoThread thread({"a-name-longer-than-fifteen", "test", 10, -1, std::size_t{1024} * 1024},
                    [&] { pthread_getname_np(pthread_self(), name.data(), name.size()); });
  thread.join();
  EXPECT_EQ(std::string(name.data()), "a-name-longer-t");
}

cpu_set_t cpus_of_this_thread() {
  cpu_set_t set;
  CPU_ZERO(&set);
  pthread_getaffinity_np(pthread_self(), sizeof set, &set);
  return set;
}

TEST(KeepOffCpu, TheCallerAndTheThreadsItStartsLeaveThatCpuAndAPinnedThreadMayStillUseIt) {
  const cpu_set_t all = cpus_of_this_thread();
  if (CPU_COUNT(&all) < 2) {
    GTEST_SKIP() << "one CPU: nowhere else to go";
  }
  std::size_t last = 0;
  for (std::size_t cpu = 0; cpu < CPU_SETSIZE; ++cpu) {
    if (CPU_ISSET(cpu, &all)) {
      last = cpu;
    }
  }
  // On a thread of its own, so that the test process keeps its CPUs.
  std::thread([&] {
    EXPECT_EQ(keep_off_cpu(-1), "");
    EXPECT_EQ(CPU_COUNT(&all), [] {
      const cpu_set_t s = cpus_of_this_thread();
      return CPU_COUNT(&s);
    }()) << "-1 changes nothing";
    ASSERT_EQ(keep_off_cpu(static_cast<int>(last)), "");
    const cpu_set_t after = cpus_of_this_thread();
    EXPECT_FALSE(CPU_ISSET(last, &after));
    EXPECT_EQ(CPU_COUNT(&after), CPU_COUNT(&all) - 1);
    std::thread([&] {
      const cpu_set_t child = cpus_of_this_thread();
      EXPECT_FALSE(CPU_ISSET(last, &child)) << "a thread started later inherits it";
    }).join();
    bool on_last = false;
    FifoThread pinned({"pinned", "test", 10, static_cast<int>(last), std::size_t{1024} * 1024},
                      [&] {
                        const cpu_set_t mine = cpus_of_this_thread();
                        on_last = CPU_COUNT(&mine) == 1 && CPU_ISSET(last, &mine);
                      });
    pinned.join();
    EXPECT_TRUE(on_last) << "the loop's thread is pinned there all the same";
  }).join();
}

TEST(KeepOffCpu, TheOnlyCpuLeftIsKeptAndSaidSo) {
  std::thread([] {
    cpu_set_t one;
    CPU_ZERO(&one);
    const cpu_set_t all = cpus_of_this_thread();
    std::size_t first = 0;
    while (!CPU_ISSET(first, &all)) {
      ++first;
    }
    CPU_SET(first, &one);
    ASSERT_EQ(pthread_setaffinity_np(pthread_self(), sizeof one, &one), 0);
    const std::string why = keep_off_cpu(static_cast<int>(first));
    EXPECT_NE(why.find("the only one"), std::string::npos) << why;
    const cpu_set_t after = cpus_of_this_thread();
    EXPECT_TRUE(CPU_ISSET(first, &after));
  }).join();
}

}  // namespace
}  // namespace qbeam::rt
