#pragma once
// An Arduino Uno running StandardFirmata, on a pseudo-terminal, with the core plant model behind
// it: the board's side of the protocol written independently of the daemon's decoder. It boots
// (announces itself) some time after the port is opened, answers the queries, drives the "servo"
// of the simulated rig and reports its "rail" at the sampling interval the host asks for.

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/simulated_rig.hpp"
#include "support/board.hpp"

namespace qbeam::test {

class FakeArduino : public Board {
 public:
  struct Options {
    bool banner = true;         ///< announce after the port opens (an Uno that resets)
    double boot_delay_s = 0.3;  ///< a real Uno takes 2–3 s
    int firmware_minor = 5;     ///< StandardFirmata 2.5 (4: 2.4, whose minimum interval is 10 ms)
    double ball_start_m = 0.10;
    std::uint64_t seed = 11;
    bool answer_queries = true;  ///< false: a board that says nothing at all
    Linkage linkage;
  };

  explicit FakeArduino(const Options& options) : FakeArduino(options, ExperimentConfig{}) {}
  FakeArduino(const Options& options, const ExperimentConfig& config)
      : options_(options), config_(config), rig_(config.plant, config.sensor, options.seed) {
    rig_.place_ball(options.ball_start_m);
    sysex_.reserve(256);
    open_pty();
    thread_ = std::thread([this] { run(); });
  }
  FakeArduino(const FakeArduino&) = delete;
  FakeArduino& operator=(const FakeArduino&) = delete;
  FakeArduino(FakeArduino&&) = delete;
  FakeArduino& operator=(FakeArduino&&) = delete;
  ~FakeArduino() override {
    stop_ = true;
    thread_.join();
    close_master();
  }

  /// The board's port (/dev/pts/N).
  std::string path() override {
    const std::lock_guard<std::mutex> lock(mutex_);
    return path_;
  }
  /// The cable is pulled: the pseudo-terminal goes away.
  void unplug() override {
    const std::lock_guard<std::mutex> lock(mutex_);
    close_master();
  }
  /// Plugged in again: a new pseudo-terminal (a new path, as a USB device may get).
  void plug_in() override {
    const std::lock_guard<std::mutex> lock(mutex_);
    open_pty();
  }
  /// Raw bytes into the board's output, between its messages.
  void inject(const std::vector<std::uint8_t>& bytes) override {
    const std::lock_guard<std::mutex> lock(mutex_);
    send_locked(bytes.data(), bytes.size());
  }
  /// The rail reads this value whatever the ball does (-1: the real reading again).
  void stick_at(int adc) { stuck_adc_ = adc; }
  /// Stops (or resumes) the analog reports, as a hung sketch would.
  void pause_reports(bool paused) { paused_ = paused; }
  void place_ball(double position_m) override {
    const std::lock_guard<std::mutex> lock(mutex_);
    rig_.place_ball(position_m, beam_rad_);
  }
  /// A hand holding the ball at `position_m` (NaN: let go), as calibrate's prompts ask; a placed
  /// ball rolls away on a beam that is not yet level.
  void hold_ball(double position_m) override {
    const std::lock_guard<std::mutex> lock(mutex_);
    held_m_ = position_m;
    if (!std::isnan(held_m_)) {
      rig_.place_ball(held_m_, beam_rad_);
    }
  }

  // What the host did.
  [[nodiscard]] int opens() const override { return opens_; }
  [[nodiscard]] int version_queries() const { return version_queries_; }
  [[nodiscard]] int servo_writes() const override { return servo_writes_; }
  [[nodiscard]] double servo_deg() const override { return servo_deg_; }
  /// When the newest servo command arrived (steady_clock, ns since its epoch).
  [[nodiscard]] std::int64_t servo_written_ns() const { return servo_written_ns_; }
  [[nodiscard]] int sampling_interval_ms() const { return interval_ms_; }
  [[nodiscard]] bool reporting() const { return reporting_; }
  [[nodiscard]] int servo_pulse_min_us() const { return pulse_min_us_; }
  [[nodiscard]] double position_m() override {
    const std::lock_guard<std::mutex> lock(mutex_);
    return rig_.model().state().position_m;
  }

 private:
  void open_pty() {
    path_ = open_board_pty(master_);
    host_open_ = false;
    parser_state_ = 0;
    sysex_.clear();
  }
  void close_master() {
    if (master_ >= 0) {
      ::close(master_);
      master_ = -1;
    }
  }

  void send_locked(const std::uint8_t* bytes, std::size_t size) {
    if (master_ < 0 || !host_open_) {
      return;
    }
    std::size_t done = 0;
    for (int tries = 0; done < size && tries < 100; ++tries) {
      const ssize_t n = ::write(master_, bytes + done, size - done);
      if (n > 0) {
        done += static_cast<std::size_t>(n);
      } else {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    }
  }
  void send_locked(std::initializer_list<std::uint8_t> bytes) {
    std::array<std::uint8_t, 8> out{};  // no allocation: the loop's allocation test runs beside
    std::size_t n = 0;
    for (const std::uint8_t b : bytes) {
      out[n++] = b;
    }
    send_locked(out.data(), n);
  }

  void send_version_locked() {
    send_locked({0xF9, 2, static_cast<std::uint8_t>(options_.firmware_minor)});
  }
  void send_firmware_locked() {
    std::vector<std::uint8_t> out{0xF0, 0x79, 2,
                                  static_cast<std::uint8_t>(options_.firmware_minor)};
    for (const char c : std::string("StandardFirmata.ino")) {
      out.push_back(static_cast<std::uint8_t>(c & 0x7F));
      out.push_back(static_cast<std::uint8_t>((c >> 7) & 0x7F));
    }
    out.push_back(0xF7);
    send_locked(out.data(), out.size());
  }
  void send_capabilities_locked() {
    // The Uno: D0–D1 serial, D2–D13 digital (servo on each, PWM on 3, 5, 6, 9, 10, 11),
    // A0–A5 = D14–D19 analog and digital.
    std::vector<std::uint8_t> out{0xF0, 0x6C};
    for (int pin = 0; pin < 20; ++pin) {
      if (pin >= 2) {
        out.insert(out.end(), {0x00, 0x01, 0x01, 0x01, 0x0B, 0x01});
      }
      if (pin == 3 || pin == 5 || pin == 6 || pin == 9 || pin == 10 || pin == 11) {
        out.insert(out.end(), {0x03, 0x08});
      }
      if (pin >= 2 && pin < 20) {
        out.insert(out.end(), {0x04, 0x0E});
      }
      if (pin >= 14) {
        out.insert(out.end(), {0x02, 0x0A});
      }
      out.push_back(0x7F);
    }
    out.push_back(0xF7);
    send_locked(out.data(), out.size());
  }
  void send_mapping_locked() {
    std::vector<std::uint8_t> out{0xF0, 0x6A};
    for (int pin = 0; pin < 20; ++pin) {
      out.push_back(pin >= 14 ? static_cast<std::uint8_t>(pin - 14) : 0x7F);
    }
    out.push_back(0xF7);
    send_locked(out.data(), out.size());
  }

  /// One byte from the host: StandardFirmata's own parsing (lengths by command).
  void host_byte_locked(std::uint8_t b) {
    if (in_sysex_) {
      if (b == 0xF7) {
        in_sysex_ = false;
        sysex_locked();
      } else {
        sysex_.push_back(b);
      }
      return;
    }
    if ((b & 0x80) != 0) {
      command_ = b;
      need_ = 0;
      have_ = 0;
      const std::uint8_t high = b & 0xF0;
      if (b == 0xF0) {
        in_sysex_ = true;
        sysex_.clear();
      } else if (b == 0xF9) {
        ++version_queries_;
        if (options_.answer_queries) {
          send_version_locked();
        }
      } else if (b == 0xFF) {
        reporting_ = false;
      } else if (high == 0xE0 || high == 0x90 || b == 0xF4 || b == 0xF5) {
        need_ = 2;
      } else if (high == 0xC0 || high == 0xD0) {
        need_ = 1;
      }
      return;
    }
    if (need_ == 0) {
      return;
    }
    data_[static_cast<std::size_t>(have_++)] = b;
    if (have_ < need_) {
      return;
    }
    need_ = 0;
    const std::uint8_t high = command_ & 0xF0;
    if (high == 0xE0 && (command_ & 0x0F) == 9) {
      servo_value_locked(data_[0] | (data_[1] << 7));
    } else if (high == 0xC0 && (command_ & 0x0F) == 0) {
      reporting_ = data_[0] != 0;
    }
  }
  void sysex_locked() {
    if (sysex_.empty() || !options_.answer_queries) {
      return;
    }
    switch (sysex_[0]) {
      case 0x79:
        send_firmware_locked();
        break;
      case 0x6B:
        send_capabilities_locked();
        break;
      case 0x69:
        send_mapping_locked();
        break;
      case 0x7A:
        if (sysex_.size() >= 3) {
          const int requested = sysex_[1] | (sysex_[2] << 7);
          interval_ms_ = std::max(requested, options_.firmware_minor >= 5 ? 1 : 10);
        }
        break;
      case 0x70:
        if (sysex_.size() >= 6) {
          pulse_min_us_ = sysex_[2] | (sysex_[3] << 7);
          pulse_max_us_ = sysex_[4] | (sysex_[5] << 7);
        }
        break;
      default:
        break;
    }
  }
  void servo_value_locked(int value) {
    // StandardFirmata's analogWrite on a servo pin: below 544 degrees, from 544 on µs.
    const int lo = pulse_min_us_;
    const int hi = pulse_max_us_;
    const double deg = value < 544 ? value : 180.0 * (std::clamp(value, lo, hi) - lo) / (hi - lo);
    servo_deg_ = deg;
    servo_written_ns_ = std::chrono::duration_cast<std::chrono::nanoseconds>(
                            std::chrono::steady_clock::now().time_since_epoch())
                            .count();
    catch_up_locked();  // the old angle held until now
    beam_rad_ = options_.linkage.beam_rad(deg);
    ++servo_writes_;
  }

  /// The plant runs on the wall clock: each step covers the time since the last one, at the angle
  /// the servo held meanwhile, so a second of the host's is a second of the ball's and a command
  /// acts from when it arrived.
  void catch_up_locked() {
    const auto now = std::chrono::steady_clock::now();
    rig_.advance(std::chrono::duration<double>(now - last_step_).count(), beam_rad_);
    last_step_ = now;
  }

  void run() {
    run_as_hardware();
    using clock = std::chrono::steady_clock;
    auto next_report = clock::now();
    auto boot_at = clock::time_point::max();
    std::array<std::uint8_t, 256> buffer{};
    while (!stop_) {
      {
        const std::lock_guard<std::mutex> lock(mutex_);
        if (master_ >= 0) {
          pollfd pfd{master_, POLLIN, 0};
          ::poll(&pfd, 1, 0);
          const bool open_now = (pfd.revents & POLLHUP) == 0;
          if (open_now && !host_open_) {  // DTR: the Uno resets and boots
            host_open_ = true;
            ++opens_;
            reporting_ = false;
            boot_at = clock::now() + std::chrono::duration_cast<clock::duration>(
                                         std::chrono::duration<double>(options_.boot_delay_s));
          } else if (!open_now && host_open_) {
            host_open_ = false;
          }
          if (host_open_ && options_.banner && clock::now() >= boot_at) {
            boot_at = clock::time_point::max();
            send_version_locked();
            send_firmware_locked();
          }
          if (host_open_ && (pfd.revents & POLLIN) != 0) {
            const ssize_t n = ::read(master_, buffer.data(), buffer.size());
            for (ssize_t i = 0; i < n; ++i) {
              host_byte_locked(buffer[static_cast<std::size_t>(i)]);
            }
          }
          const auto now = clock::now();
          if (now >= next_report) {
            catch_up_locked();
            if (!std::isnan(held_m_)) {
              rig_.place_ball(held_m_, beam_rad_);
            }
            // Reports keep their own schedule (the sketch's millis() test), and skip what a
            // stalled thread missed rather than bursting to catch up.
            next_report += std::chrono::milliseconds(interval_ms_);
            if (next_report <= now) {
              next_report = now + std::chrono::milliseconds(interval_ms_);
            }
            if (host_open_ && reporting_ && !paused_) {
              const double x = rig_.measure().position_m;
              int adc = static_cast<int>(
                  std::lround(std::clamp(x / config_.plant.beam_length_m, 0.0, 1.0) * 1023.0));
              if (stuck_adc_ >= 0) {
                adc = stuck_adc_;
              }
              send_locked({0xE0, static_cast<std::uint8_t>(adc & 0x7F),
                           static_cast<std::uint8_t>((adc >> 7) & 0x7F)});
            }
          }
        }
      }
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
  }

  const Options options_;
  const ExperimentConfig config_;
  std::mutex mutex_;
  SimulatedRig rig_;
  int master_ = -1;
  std::string path_;
  bool host_open_ = false;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  // parser
  bool in_sysex_ = false;
  std::vector<std::uint8_t> sysex_;
  std::uint8_t command_ = 0;
  int need_ = 0;
  int have_ = 0;
  std::array<int, 2> data_{};  // indexed by have_
  int parser_state_ = 0;
  // board state
  std::atomic<int> interval_ms_{19};  // StandardFirmata's default
  std::atomic<bool> reporting_{false};
  std::atomic<bool> paused_{false};
  std::atomic<int> stuck_adc_{-1};
  std::atomic<int> opens_{0};
  std::atomic<int> version_queries_{0};
  std::atomic<int> servo_writes_{0};
  std::atomic<double> servo_deg_{90.0};
  std::atomic<std::int64_t> servo_written_ns_{0};
  std::atomic<int> pulse_min_us_{544};
  std::atomic<int> pulse_max_us_{2400};
  double beam_rad_ = 0.0;
  std::chrono::steady_clock::time_point last_step_ = std::chrono::steady_clock::now();
  double held_m_ = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace qbeam::test
