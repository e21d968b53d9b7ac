// The cache behind GET /status and GET /q: one render per key, shared until the key changes, the
// body ages out or a request invalidates it; concurrent readers share one render.
#include "api_backend/body_cache.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <string>
#include <thread>
#include <vector>

namespace qbeam::daemon {
namespace {

TEST(BodyCache, RendersOncePerKeyAndAgainWhenTheKeyChanges) {
  BodyCache cache;
  int renders = 0;
  auto render = [&] { return "body " + std::to_string(++renders); };
  const auto first = cache.get({1, 1}, 0, render);
  const auto again = cache.get({1, 1}, 1'000'000'000'000, render);  // no age limit: still shared
  EXPECT_EQ(first.get(), again.get());
  EXPECT_EQ(*again, "body 1");
  EXPECT_EQ(*cache.get({1, 2}, 0, render), "body 2");  // the second version moved
  EXPECT_EQ(*cache.get({2, 2}, 0, render), "body 3");
  EXPECT_EQ(*first, "body 1");  // a body already handed out is never changed under its reader
  EXPECT_EQ(renders, 3);
}

TEST(BodyCache, AgesOutAndIsRenderedAgainAfterAChange) {
  BodyCache cache(20'000'000);
  int renders = 0;
  auto render = [&] { return std::to_string(++renders); };
  EXPECT_EQ(*cache.get({7, 7}, 100'000'000, render), "1");
  EXPECT_EQ(*cache.get({7, 7}, 119'999'999, render), "1");
  EXPECT_EQ(*cache.get({7, 7}, 120'000'000, render), "2");  // 20 ms old
  cache.invalidate();
  EXPECT_EQ(*cache.get({7, 7}, 120'000'001, render), "3");
}

TEST(BodyCache, AFailedRenderKeepsTheBodyBeforeIt) {
  BodyCache cache;
  EXPECT_EQ(*cache.get({1, 0}, 0, [] { return std::string("one"); }), "one");
  EXPECT_THROW((void)cache.get({2, 0}, 0, []() -> std::string { throw std::runtime_error("x"); }),
               std::runtime_error);
  EXPECT_EQ(*cache.get({1, 0}, 0, [] { return std::string("not rendered"); }), "one");
}

TEST(BodyCache, ReadersOnManyThreadsShareOneRender) {
  BodyCache cache;
  std::atomic<int> renders{0};
  std::vector<std::thread> readers;
  readers.reserve(8);
  std::atomic<int> wrong{0};
  for (int t = 0; t < 8; ++t) {
    readers.emplace_back([&] {
      for (int i = 0; i < 1000; ++i) {
        const auto body = cache.get({5, 5}, 0, [&] {
          renders.fetch_add(1);
          return std::string(4096, 'q');
        });
        if (body->size() != 4096) {
          wrong.fetch_add(1);
        }
      }
    });
  }
  for (auto& r : readers) {
    r.join();
  }
  EXPECT_EQ(renders.load(), 1);
  EXPECT_EQ(wrong.load(), 0);
}

}  // namespace
}  // namespace qbeam::daemon
