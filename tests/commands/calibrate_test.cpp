// `qbeamd calibrate` against the fake Uno and the emulated Uno running the real StandardFirmata:
// a person's answers on a pipe, the prompts read back from another, the ball moved between them
// as the person would.
#include "commands/calibrate.hpp"

#include <gtest/gtest.h>
#include <poll.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <ext/stdio_filebuf.h>
#include <fstream>
#include <future>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <thread>

#include "commands/experiment.hpp"
#include "support/board.hpp"
#include "support/fake_arduino.hpp"
#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

using namespace std::chrono_literals;

class CalibrateTest : public test::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    ASSERT_EQ(pipe(answers_), 0);
    ASSERT_EQ(pipe(prompts_), 0);
  }
  void TearDown() override {
    end_input();
    ::close(prompts_[0]);
    TempDirTest::TearDown();
  }
  /// The person walks away: the command reads the end of its input (and saves nothing).
  void end_input() {
    if (answers_[1] >= 0) {
      ::close(answers_[1]);
      answers_[1] = -1;
    }
  }
  /// The command running on its thread. A test that stops early (a failed ASSERT) leaves it
  /// waiting for an answer; going out of scope ends the input first, so that waiting for the
  /// thread ends too and the test fails at once rather than at ctest's timeout.
  class Running {
   public:
    Running(CalibrateTest& test, std::future<std::string> done)
        : test_(test), done_(std::move(done)) {}
    Running(const Running&) = delete;
    Running& operator=(const Running&) = delete;
    Running(Running&&) = delete;
    Running& operator=(Running&&) = delete;
    ~Running() {
      if (done_.valid()) {
        test_.end_input();
        done_.wait();
      }
    }
    std::string get() { return done_.get(); }

   private:
    CalibrateTest& test_;
    std::future<std::string> done_;
  };
  /// Runs the command on its own thread over the two pipes.
  [[nodiscard]] Running run(const CalibrateOptions& options) {
    return {*this, std::async(std::launch::async, [this, options] {
              __gnu_cxx::stdio_filebuf<char> in_buf(answers_[0], std::ios::in);
              __gnu_cxx::stdio_filebuf<char> out_buf(prompts_[1], std::ios::out);
              std::istream in(&in_buf);
              std::ostream out(&out_buf);
              std::string error;
              try {
                run_calibrate_command(options, in, out);
              } catch (const UsageError& e) {
                error = e.what();
              } catch (const std::exception& e) {
                error = e.what();
              }
              out.flush();
              return error;  // the filebufs close both pipe ends here
            })};
  }
  /// The command's options for the fake board behind dir_/arduino.
  CalibrateOptions options_for(test::Board& board) const {
    board.link_at(dir_ / "arduino");
    CalibrateOptions options;
    options.serial = (dir_ / "arduino").string();
    options.state_dir = (dir_ / "state").string();
    if (dynamic_cast<test::FakeArduino*>(&board) != nullptr) {
      options.assignments = {"rig.banner_timeout_s=1"};  // the real firmware takes 2.9 s
    }
    return options;
  }
  /// Reads what the command printed next; false once `deadline` passed or the prompts ended.
  bool read_more(std::chrono::steady_clock::time_point deadline) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    pollfd readable{prompts_[0], POLLIN, 0};
    if (left <= 0ms || ::poll(&readable, 1, static_cast<int>(left.count())) <= 0) {
      return false;
    }
    std::array<char, 512> buffer{};
    const ssize_t n = ::read(prompts_[0], buffer.data(), buffer.size());
    if (n <= 0) {
      return false;
    }
    seen_.append(buffer.data(), static_cast<std::size_t>(n));
    return true;
  }
  /// Reads the prompts until `marker` appears, for at most 15 s.
  bool wait_for(const std::string& marker) {
    const auto deadline = std::chrono::steady_clock::now() + 15s;
    do {
      const auto at = seen_.find(marker, consumed_);
      if (at != std::string::npos) {
        consumed_ = at + marker.size();
        return true;
      }
    } while (read_more(deadline));
    return false;
  }
  /// As a person watches the live reading before pressing Enter: waits (at most 15 s) until it
  /// shows the ball within 0.5 cm of `position_cm`. Reports arrive in order, so what arrives
  /// after that is no older. The emulated Uno runs behind real time on a loaded machine, and a
  /// report it sends just after Enter may still show the ball where it was before it was held.
  bool wait_for_live_near(double position_cm) {
    const auto deadline = std::chrono::steady_clock::now() + 15s;
    do {
      for (auto at = seen_.find("live: ", consumed_); at != std::string::npos;
           at = seen_.find("live: ", consumed_)) {
        const auto cm_at = seen_.find(" (", at);
        const auto end = seen_.find(" cm)", at);
        if (cm_at == std::string::npos || end == std::string::npos) {
          break;  // the rest of this reading is still on its way
        }
        consumed_ = end + 4;
        if (std::abs(std::strtod(seen_.c_str() + cm_at + 2, nullptr) - position_cm) <= 0.5) {
          return true;
        }
      }
    } while (read_more(deadline));
    return false;
  }
  void answer(const std::string& line) {
    const std::string text = line + "\n";
    ASSERT_EQ(::write(answers_[1], text.data(), text.size()), static_cast<ssize_t>(text.size()));
  }

  /// Steps 1-2 as a person does them: each end held, then the ball let go; up to the level.
  void hold_both_ends(test::Board& board) {
    ASSERT_TRUE(wait_for("1/4")) << seen_;
    board.hold_ball(0.0);
    ASSERT_TRUE(wait_for_live_near(0.0)) << seen_;
    answer("");
    ASSERT_TRUE(wait_for("2/4")) << seen_;
    board.hold_ball(0.40);
    ASSERT_TRUE(wait_for_live_near(40.0)) << seen_;
    answer("");
    ASSERT_TRUE(wait_for("deg> ")) << seen_;
    board.hold_ball(std::numeric_limits<double>::quiet_NaN());  // both ends read: let go
  }
  /// Steps 1-3, the level kept as it is; up to the sign question.
  void ends_then_level(test::Board& board) {
    hold_both_ends(board);
    answer("");
    ASSERT_TRUE(wait_for("[y/n]")) << seen_;
  }

  int answers_[2]{-1, -1};  // NOLINT(modernize-avoid-c-arrays): pipe(2)
  int prompts_[2]{-1, -1};  // NOLINT(modernize-avoid-c-arrays)
  std::string seen_;
  std::size_t consumed_ = 0;
};

/// On both boards.
class Calibrate : public CalibrateTest, public ::testing::WithParamInterface<test::BoardKind> {
 protected:
  std::unique_ptr<test::Board> board() const { return test::make_board(GetParam()); }
};
/// With a fault only the fake can make.
using CalibrateOnTheFake = CalibrateTest;

TEST_P(Calibrate, WalksThroughEveryStepAndSavesTheResult) {
  const auto rig = board();
  test::Board& board = *rig;
  auto done = run(options_for(board));
  hold_both_ends(board);
  answer("95");
  ASSERT_TRUE(wait_for("deg> ")) << seen_;
  answer("+");
  ASSERT_TRUE(wait_for("deg> ")) << seen_;
  answer("sideways");  // not an angle: asked again
  ASSERT_TRUE(wait_for("not an angle")) << seen_;
  ASSERT_TRUE(wait_for("deg> ")) << seen_;
  std::this_thread::sleep_for(100ms);  // the servo pulses every 20 ms
  EXPECT_NEAR(board.servo_deg(), 96.0, 0.2);
  answer("");
  ASSERT_TRUE(wait_for("[y/n]")) << seen_;
  std::this_thread::sleep_for(100ms);          // the servo pulses every 20 ms
  EXPECT_NEAR(board.servo_deg(), 106.0, 0.2);  // 10 degrees further, to show the direction
  answer("y");
  ASSERT_TRUE(wait_for("tilt?")) << seen_;
  answer("5");
  EXPECT_EQ(done.get(), "");
  wait_for("saved");
  const auto saved = nlohmann::json::parse(test::slurp(dir_ / "state" / "calibration.json"));
  EXPECT_NEAR(saved.at("adc_points")[0].at("adc").get<double>(), 0.0, 15.0);
  EXPECT_EQ(saved.at("adc_points")[0].at("position_cm"), 0.0);
  EXPECT_NEAR(saved.at("adc_points")[1].at("adc").get<double>(), 1023.0, 15.0);
  EXPECT_EQ(saved.at("adc_points")[1].at("position_cm"), 40.0);
  EXPECT_EQ(saved.at("servo").at("level_deg"), 96.0);
  EXPECT_EQ(saved.at("servo").at("sign"), 1);
  EXPECT_EQ(saved.at("servo").at("deg_per_beam_deg"), 2.0);
  std::this_thread::sleep_for(100ms);         // the emulated servo's next pulses
  EXPECT_NEAR(board.servo_deg(), 96.0, 0.2);  // left level
}

TEST_P(Calibrate, ReadsOnlyWhatArrivesAfterEnterAndOnlyAStillBall) {
  // The person pauses with the ball mid-rail, then holds it at the far end and presses Enter at
  // once: the reports from the pause are not averaged in. A ball that still moves while it is
  // sampled is refused, and the step asked again.
  const auto rig = board();
  test::Board& board = *rig;
  auto done = run(options_for(board));
  ASSERT_TRUE(wait_for("1/4")) << seen_;
  board.hold_ball(0.0);
  ASSERT_TRUE(wait_for_live_near(0.0)) << seen_;  // the reading shows while the ball is held
  answer("");
  ASSERT_TRUE(wait_for("2/4")) << seen_;
  std::atomic<bool> wiggle{true};
  std::thread hand([&] {
    for (int i = 0; wiggle.load(); ++i) {
      board.hold_ball(i % 2 == 0 ? 0.30 : 0.40);
      std::this_thread::sleep_for(30ms);
    }
  });
  answer("");
  ASSERT_TRUE(wait_for("the reading moved from")) << seen_;
  wiggle = false;
  hand.join();
  board.hold_ball(0.20);
  std::this_thread::sleep_for(1s);  // a second of reports from mid-rail wait in the port
  board.hold_ball(0.40);
  answer("");
  ASSERT_TRUE(wait_for("deg> ")) << seen_;
  board.hold_ball(std::numeric_limits<double>::quiet_NaN());
  answer("");
  ASSERT_TRUE(wait_for("[y/n]")) << seen_;
  answer("y");
  ASSERT_TRUE(wait_for("tilt?")) << seen_;
  answer("");
  EXPECT_EQ(done.get(), "");
  const auto saved = nlohmann::json::parse(test::slurp(dir_ / "state" / "calibration.json"));
  EXPECT_NEAR(saved.at("adc_points")[0].at("adc").get<double>(), 0.0, 15.0);
  EXPECT_NEAR(saved.at("adc_points")[1].at("adc").get<double>(), 1023.0, 15.0);
}

TEST_P(Calibrate, ALinkageThatCannotReachTheAngleLimitIsCheckedWhenAnswered) {
  // The rig's true ratio is 4.5 (2.222 degrees of tilt for the 10-degree test): from level at
  // 90 the servo reaches ±19.998 degrees, short of the ±20 limit. Said at once, with the limit
  // it can hold offered; a tilt that is no angle is asked again.
  const auto rig = board();
  test::Board& board = *rig;
  auto done = run(options_for(board));
  ends_then_level(board);
  answer("y");
  ASSERT_TRUE(wait_for("tilt?")) << seen_;
  answer("a lot");
  ASSERT_TRUE(wait_for("is not a positive angle")) << seen_;
  ASSERT_TRUE(wait_for("tilt?")) << seen_;
  answer("0.5");  // ratio 20: outside 0.1-10
  ASSERT_TRUE(wait_for("one from 0.1 to 10 is expected")) << seen_;
  ASSERT_TRUE(wait_for("tilt?")) << seen_;
  answer("2.222");
  ASSERT_TRUE(wait_for("reach only ±19.9 degrees")) << seen_;
  ASSERT_TRUE(wait_for("angle limit? [y")) << seen_;
  answer("y");
  EXPECT_EQ(done.get(), "");
  const auto saved = nlohmann::json::parse(test::slurp(dir_ / "state" / "calibration.json"));
  EXPECT_NEAR(saved.at("servo").at("deg_per_beam_deg").get<double>(), 4.5, 0.01);
  EXPECT_EQ(saved.at("servo").at("beam_limit_deg"), 19.9);
}

TEST_F(CalibrateOnTheFake, ARailThatDoesNotMoveSavesNothing) {
  test::FakeArduino board(test::FakeArduino::Options{});
  board.stick_at(512);
  auto done = run(options_for(board));
  ASSERT_TRUE(wait_for("1/4")) << seen_;
  answer("");
  ASSERT_TRUE(wait_for("2/4")) << seen_;
  answer("");
  const std::string error = done.get();
  EXPECT_NE(error.find("the two ends read 512.0 and 512.0"), std::string::npos) << error;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "state" / "calibration.json"));
}

TEST_P(Calibrate, ByTiltTheRigFindsItsEndsAndDirectionWithNobodyThere) {
  const auto rig = board();
  test::Board& board = *rig;
  CalibrateOptions options = options_for(board);
  options.by_tilt = true;
  options.keep_linkage = true;
  auto done = run(options);
  end_input();  // nobody answers anything
  EXPECT_EQ(done.get(), "");
  wait_for("saved");
  EXPECT_NE(seen_.find("the ball rests at"), std::string::npos) << seen_;
  EXPECT_EQ(seen_.find("[y/n]"), std::string::npos) << seen_;
  const auto saved = nlohmann::json::parse(test::slurp(dir_ / "state" / "calibration.json"));
  // The readings at the two end stops, as a person holding the ball there reads them.
  EXPECT_NEAR(saved.at("adc_points")[0].at("adc").get<double>(), 0.0, 15.0);
  EXPECT_EQ(saved.at("adc_points")[0].at("position_cm"), 0.0);
  EXPECT_NEAR(saved.at("adc_points")[1].at("adc").get<double>(), 1023.0, 15.0);
  EXPECT_EQ(saved.at("adc_points")[1].at("position_cm"), 40.0);
  EXPECT_EQ(saved.at("servo").at("sign"), 1);  // the board's servo lowers the far end
  EXPECT_EQ(saved.at("servo").at("level_deg"), 90.0);
  EXPECT_EQ(saved.at("servo").at("deg_per_beam_deg"), 1.0);
  std::this_thread::sleep_for(100ms);
  EXPECT_NEAR(board.servo_deg(), 90.0, 0.2);  // left level
  std::cout << seen_;
}

TEST_F(CalibrateOnTheFake, ByTiltThePersonOnlyLevelsTheBeamAndGivesTheTilt) {
  test::FakeArduino board(test::FakeArduino::Options{});
  CalibrateOptions options = options_for(board);
  options.by_tilt = true;
  auto done = run(options);
  ASSERT_TRUE(wait_for("deg> ")) << seen_;
  answer("92");
  ASSERT_TRUE(wait_for("deg> ")) << seen_;
  answer("");
  ASSERT_TRUE(wait_for("tilt?")) << seen_;
  answer("5");
  EXPECT_EQ(done.get(), "");
  EXPECT_EQ(seen_.find("[y/n]"), std::string::npos) << "the direction came from the tilt";
  const auto saved = nlohmann::json::parse(test::slurp(dir_ / "state" / "calibration.json"));
  EXPECT_EQ(saved.at("servo").at("level_deg"), 92.0);
  EXPECT_EQ(saved.at("servo").at("deg_per_beam_deg"), 2.0);
  EXPECT_EQ(saved.at("servo").at("sign"), 1);
}

TEST_F(CalibrateOnTheFake, ByTiltARailThatDoesNotMoveSavesNothing) {
  test::FakeArduino board(test::FakeArduino::Options{});
  board.stick_at(512);
  CalibrateOptions options = options_for(board);
  options.by_tilt = true;
  options.keep_linkage = true;
  auto done = run(options);
  const std::string error = done.get();
  EXPECT_NE(error.find("the ends read 512.0 and 512.0 with the beam tilted either way"),
            std::string::npos)
      << error;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "state" / "calibration.json"));
}

TEST_P(Calibrate, InputThatEndsEarlySavesNothing) {
  const auto rig = board();
  test::Board& board = *rig;
  auto done = run(options_for(board));
  ASSERT_TRUE(wait_for("1/4")) << seen_;
  end_input();
  EXPECT_NE(done.get().find("nothing saved"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(dir_ / "state" / "calibration.json"));
}

INSTANTIATE_TEST_SUITE_P(Boards, Calibrate,
                         ::testing::Values(test::BoardKind::fake, test::BoardKind::uno),
                         [](const auto& param_info) { return test::board_name(param_info.param); });

}  // namespace
}  // namespace qbeam::daemon
