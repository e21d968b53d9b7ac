#pragma once
/// @file The server's connection threads: cpp-httplib runs each connection on one thread until it
/// closes, so a fixed pool is exhausted by as many slow or idle clients as it has threads (a
/// slow-loris client trickling its headers holds its thread indefinitely). This pool keeps
/// `min_threads` and adds a thread whenever every one is busy, up to `max_threads`; threads above
/// the minimum end after `idle` without work.

#include <httplib.h>

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <thread>

#include "qbeam/core/thread_safety.hpp"

namespace qbeam::api {

class ConnectionPool final : public httplib::TaskQueue {
 public:
  ConnectionPool(std::size_t min_threads, std::size_t max_threads,
                 std::chrono::milliseconds idle = std::chrono::seconds(30))
      : min_(min_threads), max_(std::max(min_threads, max_threads)), idle_timeout_(idle) {
    const MutexLock lock(mutex_);
    for (std::size_t i = 0; i < min_; ++i) {
      spawn_locked();
    }
  }
  ConnectionPool(const ConnectionPool&) = delete;
  ConnectionPool& operator=(const ConnectionPool&) = delete;
  ConnectionPool(ConnectionPool&&) = delete;
  ConnectionPool& operator=(ConnectionPool&&) = delete;
  ~ConnectionPool() override { shutdown(); }

  void enqueue(std::function<void()> fn) override {
    const MutexLock lock(mutex_);
    jobs_.push_back(std::move(fn));
    if (idle_ < jobs_.size() && threads_ < max_) {
      spawn_locked();
    }
    work_.notify_one();
  }

  /// Runs what is queued, then ends every thread.
  void shutdown() override {
    MutexLock lock(mutex_);
    stopping_ = true;
    work_.notify_all();
    done_.wait(lock.native(), [this]() QBEAM_REQUIRES(mutex_) { return threads_ == 0; });
  }

  [[nodiscard]] std::size_t threads() {
    const MutexLock lock(mutex_);
    return threads_;
  }

 private:
  void spawn_locked() QBEAM_REQUIRES(mutex_) {
    ++threads_;
    std::thread([this] { work(); }).detach();  // counted; shutdown() waits for the count
  }

  void work() {
    MutexLock lock(mutex_);
    while (true) {
      ++idle_;
      const bool woken =
          work_.wait_for(lock.native(), idle_timeout_,
                         [this]() QBEAM_REQUIRES(mutex_) { return stopping_ || !jobs_.empty(); });
      --idle_;
      if (jobs_.empty()) {
        if (stopping_ || (!woken && threads_ > min_)) {
          break;
        }
        continue;
      }
      std::function<void()> job = std::move(jobs_.front());
      jobs_.pop_front();
      lock.unlock();
      job();
      lock.lock();
    }
    --threads_;
    done_.notify_all();
  }

  const std::size_t min_;
  const std::size_t max_;
  const std::chrono::milliseconds idle_timeout_;
  Mutex mutex_;
  std::condition_variable work_;
  std::condition_variable done_;
  std::deque<std::function<void()>> jobs_ QBEAM_GUARDED_BY(mutex_);
  std::size_t threads_ QBEAM_GUARDED_BY(mutex_) = 0;
  std::size_t idle_ QBEAM_GUARDED_BY(mutex_) = 0;
  bool stopping_ QBEAM_GUARDED_BY(mutex_) = false;
};

}  // namespace qbeam::api
