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

TEST(FifoThread, ALongNameIsCutToTheKernelsLimit) {
  std::array<char, 16> name{};
  FifoThread thread({"a-name-longer-than-fifteen", "test", 10, -1, std::size_t{1024} * 1024},
                    [&] { pthread_getname_np(pthread_self(), name.data(), name.size()); });
  thread.join();
  EXPECT_EQ(std::string(name.data()), "a-name-longer-t");
}

}  // namespace
}  // namespace qbeam::rt
