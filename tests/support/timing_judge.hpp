#pragma once
// The rule for every test whose pass or fail depends on wall-clock time (docs/DEVELOPING.md lists
// them): it watches the machine beside itself (StallWatch) and answers pass, fail or
// inconclusive.
//
// - Every timing bound is a TimingJudge::expect(); nothing is reported until the verdict.
// - Pass: every bound held.
// - Fail: a bound did not hold and the machine did not stall meanwhile: the test's own failure.
// - Inconclusive: a bound did not hold while the machine stalled. The test is skipped with the
//   stall that caused it, and a record goes to <build>/test-output/timing/inconclusive/, from
//   which the ctest `timing.retry` (run after every timing test, alone) runs it once more. In
//   that run (QBEAM_TIMING_RETRY set) inconclusive again is a failure that prints both stalls.
// - Every judge's summary of the machine goes to <build>/test-output/timing/seen/, and
//   timing.retry prints them all at the end of the suite.
// Logic checks in the same test stay plain EXPECTs: they get no retry.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "support/build_paths.hpp"
#include "support/stall_watch.hpp"

namespace qbeam::test {

class TimingJudge {
 public:
  /// Watches the machine for stalls longer than `stall_s` (about the period the test judges).
  explicit TimingJudge(double stall_s) : machine_(std::make_unique<StallWatch>(stall_s)) {}
  TimingJudge(const TimingJudge&) = delete;
  TimingJudge& operator=(const TimingJudge&) = delete;
  TimingJudge(TimingJudge&&) = delete;
  TimingJudge& operator=(TimingJudge&&) = delete;
  ~TimingJudge() {
    if (!judged_) {
      judge();  // a test that returned early (an ASSERT) still reports its bounds
    }
  }

  [[nodiscard]] const StallWatch& machine() const { return *machine_; }

  /// A bound that holds on a machine that does not stall.
  void expect(bool held, const std::string& what) {
    std::cout << "[          ] timing: " << (held ? "held: " : "MISSED: ") << what << "\n";
    if (!held) {
      missed_.push_back(what);
    }
  }
  /// A figure measured in real time within `tolerance` of `target`.
  void expect_within(const std::string& what, double value, double target, double tolerance) {
    expect(std::abs(value - target) <= tolerance, what + " " + std::to_string(value) + " within " +
                                                      std::to_string(tolerance) + " of " +
                                                      std::to_string(target));
  }
  /// The loop's overruns: at most `allowed`, plus one for each time the machine itself took a
  /// whole loop period (the loop skips the periods a stall cost it, so one stall is one overrun).
  void expect_overruns_at_most(long overruns, long allowed) {
    expect(overruns <= allowed + machine_->stalls(),
           "loop overruns " + std::to_string(overruns) + " <= " + std::to_string(allowed) +
               " + the machine's stalls (" + std::to_string(machine_->stalls()) + ")");
  }

  enum class Verdict : std::uint8_t { kPass, kFail, kInconclusive, kInconclusiveTwice };
  /// The rule: a missed bound is the test's failure when the machine did not stall, inconclusive
  /// when it did, and a failure when it is inconclusive in the retry too.
  static Verdict verdict(bool missed, long stalls, bool retry) {
    if (!missed) {
      return Verdict::kPass;
    }
    if (stalls == 0) {
      return Verdict::kFail;
    }
    return retry ? Verdict::kInconclusiveTwice : Verdict::kInconclusive;
  }

  /// Judges the bounds; true when the test is inconclusive (QBEAM_TIMING_VERDICT skips it).
  bool judge() {
    judged_ = true;
    const std::string seen = machine_->summary();
    const std::string name = test_name();
    write(timing_dir() / "seen" / file_name(name), name + ": " + seen + "\n");
    const char* first = std::getenv("QBEAM_TIMING_RETRY");
    const Verdict v = verdict(!missed_.empty(), machine_->stalls(), first != nullptr);
    std::string missed;
    for (const auto& m : missed_) {
      missed += "\n  missed: " + m;
    }
    report_ = "INCONCLUSIVE: the machine stalled (" + seen + ")" + missed;
    switch (v) {
      case Verdict::kPass:
        return false;
      case Verdict::kFail:
        ADD_FAILURE() << "a timing bound missed while the machine did not stall (" << seen
                      << "): the test's own failure" << missed;
        return false;
      case Verdict::kInconclusiveTwice:
        ADD_FAILURE() << "inconclusive twice, so failed.\n  first run: " << first
                      << "\n  this run: " << report_;
        return false;
      case Verdict::kInconclusive:
        break;
    }
    std::error_code ec;
    const std::string binary = std::filesystem::read_symlink("/proc/self/exe", ec).string();
    write(timing_dir() / "inconclusive" / file_name(name),
          binary + "\n" + name + "\n" + report_ + "\n");
    std::cout << "[          ] " << report_ << "\n[          ] timing.retry runs it again\n";
    return true;
  }

  [[nodiscard]] const std::string& report() const { return report_; }
  /// Whether a bound was missed so far.
  [[nodiscard]] bool missed() const { return !missed_.empty(); }

  /// <build>/test-output/timing, where the records go.
  static std::filesystem::path timing_dir() { return build_dir() / "test-output" / "timing"; }

 private:
  static std::string test_name() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return info == nullptr ? std::string("unknown")
                           : std::string(info->test_suite_name()) + "." + info->name();
  }
  static std::string file_name(std::string name) {
    for (char& c : name) {
      if (c == '/') {
        c = '_';
      }
    }
    return name;
  }
  static void write(const std::filesystem::path& path, const std::string& text) {
    std::error_code ec;
    std::filesystem::create_directories(path.parent_path(), ec);
    std::ofstream(path, std::ios::app) << text;
  }

  std::unique_ptr<StallWatch> machine_;
  std::vector<std::string> missed_;
  std::string report_;
  bool judged_ = false;
};

}  // namespace qbeam::test

/// The verdict at the end of a timing test: skips it when inconclusive (the record is written and
/// timing.retry runs it again); a failure has been reported already.
#define QBEAM_TIMING_VERDICT(timing_judge)     \
  do {                                         \
    if ((timing_judge).judge()) {              \
      GTEST_SKIP() << (timing_judge).report(); \
    }                                          \
  } while (false)
