#pragma once
/// @file Signals taken by waiting for them rather than by a handler: blocked in the thread that
/// makes a BlockedSignals and in every thread it starts from then on, each taken by wait().

#include <csignal>
#include <initializer_list>

namespace qbeam::daemon {

class BlockedSignals {
 public:
  /// Blocks `signals` in the calling thread (and so in the threads it starts). With
  /// `restore_at_end` false they stay blocked after it: one that comes while a process shuts down
  /// then waits rather than ending it by its default action.
  explicit BlockedSignals(std::initializer_list<int> signals, bool restore_at_end = true);
  /// Gives the calling thread its mask from before back (when restore_at_end).
  ~BlockedSignals();
  BlockedSignals(const BlockedSignals&) = delete;
  BlockedSignals& operator=(const BlockedSignals&) = delete;
  BlockedSignals(BlockedSignals&&) = delete;
  BlockedSignals& operator=(BlockedSignals&&) = delete;

  /// Waits up to `timeout_s` for one of the signals: its number, or 0 when none came.
  [[nodiscard]] int wait(double timeout_s) const;
  [[nodiscard]] const sigset_t& set() const { return signals_; }

 private:
  sigset_t signals_{};
  sigset_t old_{};
  bool restore_at_end_ = true;
};

}  // namespace qbeam::daemon
