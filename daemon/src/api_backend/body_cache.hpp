#pragma once
/// @file A response body rendered once per change of what it shows, and shared by every request
/// that reads it until then: GET /status and GET /q under load cost a copy of bytes, not a JSON
/// document built and serialised per request.

#include <cstdint>
#include <memory>
#include <string>
#include <utility>

#include "qbeam/core/thread_safety.hpp"

namespace qbeam::daemon {

class BodyCache {
 public:
  using Body = std::shared_ptr<const std::string>;
  /// What the body was rendered from (the versions of the snapshots it shows).
  using Key = std::pair<std::uint64_t, std::uint64_t>;

  /// @param max_age_ns a body older than this is rendered again even under the same key (what it
  ///   shows besides the keyed snapshots: 0 for none).
  explicit BodyCache(std::int64_t max_age_ns = 0) : max_age_ns_(max_age_ns) {}

  /// The body for `key` at `now_ns`: the cached one, or `render()`'s, cached. Read the key's
  /// versions before calling: a body rendered from newer snapshots than its key only costs one
  /// more render. Server threads only (one renders while the others wait for it).
  template <class Render>
  Body get(const Key& key, std::int64_t now_ns, Render&& render) {
    const MutexLock lock(mutex_);
    if (!body_ || key != key_ || (max_age_ns_ > 0 && now_ns - built_ns_ >= max_age_ns_)) {
      body_ = std::make_shared<const std::string>(std::forward<Render>(render)());
      key_ = key;
      built_ns_ = now_ns;
    }
    return body_;
  }

  /// The next get() renders again (after a request that may have changed what the body shows).
  void invalidate() {
    const MutexLock lock(mutex_);
    body_.reset();
  }

 private:
  const std::int64_t max_age_ns_;
  Mutex mutex_;
  Body body_ QBEAM_GUARDED_BY(mutex_);
  Key key_ QBEAM_GUARDED_BY(mutex_){};
  std::int64_t built_ns_ QBEAM_GUARDED_BY(mutex_) = 0;
};

}  // namespace qbeam::daemon
