#include "uno/emulated_uno.hpp"

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>

extern "C" {
#include <simavr/avr_adc.h>
#include <simavr/avr_extint.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_hex.h>
#include <simavr/sim_io.h>
#include <simavr/sim_irq.h>
}

namespace qbeam::test {
namespace {

constexpr std::uint32_t kClockHz = 16'000'000;
constexpr std::uint32_t kFlashBytes = 32 * 1024;
/// The AVR runs this long between the pty's turns: half a USB full-speed frame.
constexpr std::int64_t kChunkNs = 500'000;
constexpr std::int64_t kPlantStepNs = 1'000'000;
constexpr double kPulseMinUs = 544.0;  // the Servo library's 0° and 180°
constexpr double kPulseMaxUs = 2400.0;
constexpr double kPi = 3.14159265358979323846;

std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::vector<std::uint8_t> read_flash_image(const std::filesystem::path& hex) {
  ihex_chunk_p chunks = nullptr;
  const int count = read_ihex_chunks(hex.c_str(), &chunks);
  if (count <= 0) {
    throw std::runtime_error("cannot read the firmware " + hex.string() + " as Intel HEX");
  }
  std::vector<std::uint8_t> image(kFlashBytes, 0xFF);
  bool fits = true;
  for (int i = 0; i < count; ++i) {
    const ihex_chunk_t& c = chunks[i];
    if (c.baseaddr + c.size > kFlashBytes) {
      fits = false;
      break;
    }
    std::memcpy(image.data() + c.baseaddr, c.data, c.size);
  }
  free_ihex_chunks(chunks);
  if (!fits) {
    throw std::runtime_error("the firmware " + hex.string() + " does not fit a 32 KiB flash");
  }
  return image;
}

void no_sleep(avr_t* /*avr*/, avr_cycle_count_t /*how_long*/) {}  // the pacing is ours

}  // namespace

EmulatedUno::EmulatedUno(const Options& options, const ExperimentConfig& config)
    : options_(options),
      config_(config),
      flash_image_(read_flash_image(options.firmware_hex)),
      rig_(config.plant, config.sensor, options.seed) {
  avr_ = avr_make_mcu_by_name("atmega328p");
  if (avr_ == nullptr || avr_init(avr_) != 0) {
    throw std::runtime_error("simavr has no atmega328p");
  }
  avr_->frequency = kClockHz;
  avr_->vcc = avr_->avcc = avr_->aref = 5000;
  avr_->sleep = no_sleep;
  std::memcpy(avr_->flash, flash_image_.data(), flash_image_.size());
  avr_->codeend = kFlashBytes - 1;

  std::uint32_t flags = 0;
  avr_ioctl(avr_, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~static_cast<std::uint32_t>(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
  avr_ioctl(avr_, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  uart_in_ = avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_register_notify(avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                          &EmulatedUno::on_uart_output, this);
  avr_irq_register_notify(avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                          &EmulatedUno::on_uart_xon, this);
  avr_irq_register_notify(avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                          &EmulatedUno::on_uart_xoff, this);
  // D9 is PB1.
  avr_irq_register_notify(avr_io_getirq(avr_, AVR_IOCTL_IOPORT_GETIRQ('B'), IOPORT_IRQ_PIN1),
                          &EmulatedUno::on_servo_pin, this);
  adc0_ = avr_io_getirq(avr_, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0);

  rig_.place_ball(options.ball_start_m);
  const std::lock_guard<std::mutex> lock(mutex_);
  open_pty_locked();
  power_up_locked();
  thread_ = std::thread([this] { run(); });
}

EmulatedUno::~EmulatedUno() {
  stop_ = true;
  thread_.join();
  close_master_locked();
  avr_terminate(avr_);
  std::free(avr_);  // NOLINT(cppcoreguidelines-no-malloc): simavr allocates it with malloc
}

std::string EmulatedUno::path() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return path_;
}

void EmulatedUno::unplug() {
  const std::lock_guard<std::mutex> lock(mutex_);
  close_master_locked();
  powered_ = false;
}

void EmulatedUno::plug_in() {
  const std::lock_guard<std::mutex> lock(mutex_);
  open_pty_locked();
  power_up_locked();
}

void EmulatedUno::inject(const std::vector<std::uint8_t>& bytes) {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (host_open_) {
    injected_.insert(injected_.end(), bytes.begin(), bytes.end());  // at the next boundary
  }
}

void EmulatedUno::inject_inside_report(const std::vector<std::uint8_t>& bytes) {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (host_open_) {
    injected_inside_.insert(injected_inside_.end(), bytes.begin(), bytes.end());
  }
}

void EmulatedUno::place_ball(double position_m) {
  const std::lock_guard<std::mutex> lock(mutex_);
  rig_.place_ball(position_m, rig_.model().state().angle_rad);
}

void EmulatedUno::hold_ball(double position_m) {
  const std::lock_guard<std::mutex> lock(mutex_);
  held_m_ = position_m;
  if (!std::isnan(held_m_)) {
    rig_.place_ball(held_m_, rig_.model().state().angle_rad);
  }
}

double EmulatedUno::servo_deg() const {
  const double us = pulse_us_;
  return us <= 0.0 ? 90.0 : 180.0 * (us - kPulseMinUs) / (kPulseMaxUs - kPulseMinUs);
}

std::vector<std::uint8_t> EmulatedUno::boot_output() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return boot_output_;
}

EmulatedUno::Intervals EmulatedUno::report_intervals() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return intervals_;
}

void EmulatedUno::clear_report_intervals() {
  const std::lock_guard<std::mutex> lock(mutex_);
  intervals_ = Intervals{};
}

double EmulatedUno::position_m() {
  const std::lock_guard<std::mutex> lock(mutex_);
  return rig_.model().state().position_m;
}

double EmulatedUno::time_ratio() const {
  const auto busy = busy_ns_.load();
  return busy <= 0 ? 0.0 : static_cast<double>(emulated_ns_.load()) / static_cast<double>(busy);
}

void EmulatedUno::open_pty_locked() {
  path_ = open_board_pty(master_);
  host_open_ = false;
}

void EmulatedUno::close_master_locked() {
  if (master_ >= 0) {
    ::close(master_);
    master_ = -1;
  }
  host_open_ = false;
}

void EmulatedUno::power_up_locked() {
  // A reset (power-up, or DTR through the auto-reset capacitor): the bootloader waits, then the
  // sketch starts from scratch. Bytes in flight are lost.
  avr_reset(avr_);
  // At reset INT0/INT1 are low-level triggered (EICRA = 0): simavr then checks PD2/PD3 on every
  // cycle, which costs half its speed, for interrupts the firmware never enables.
  avr_extint_set_strict_lvl_trig(avr_, 0, 0);
  avr_extint_set_strict_lvl_trig(avr_, 1, 0);
  powered_ = true;
  running_at_ns_ = emulated_ns_ + static_cast<std::int64_t>(options_.boot_delay_s * 1e9);
  to_board_.clear();
  injected_.clear();
  injected_inside_.clear();
  xon_ = true;
  host_need_ = 0;
  host_sysex_ = false;
  board_need_ = 0;
  board_sysex_ = false;
  last_report_ns_ = -1;
  boot_recording_ = true;
  boot_output_.clear();
  pin_high_ = false;
}

void EmulatedUno::run() {
  run_as_hardware();
  const std::int64_t start_ns = wall_ns();
  const std::int64_t emulated_at_start = emulated_ns_;
  while (!stop_) {
    const std::int64_t before = wall_ns();
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      step_locked();
    }
    busy_ns_ += wall_ns() - before;
    // Pace to real time: sleep while the AVR is ahead of the wall clock.
    const std::int64_t ahead = (emulated_ns_ - emulated_at_start) - (wall_ns() - start_ns);
    if (ahead > 1'000'000) {
      std::this_thread::sleep_for(std::chrono::nanoseconds(ahead));
    }
  }
}

void EmulatedUno::step_locked() {
  if (master_ >= 0) {
    pollfd pfd{master_, POLLIN, 0};
    ::poll(&pfd, 1, 0);
    const bool open_now = (pfd.revents & POLLHUP) == 0;
    if (open_now && !host_open_) {
      host_open_ = true;
      ++opens_;
      if (options_.reset_on_open && powered_) {
        power_up_locked();
      }
    }
    // What the host wrote before it closed the port still reaches the board, as the kernel
    // drains a USB serial port on close.
    if (host_open_ && (pfd.revents & POLLIN) != 0) {
      std::array<std::uint8_t, 256> buffer{};
      const ssize_t n = ::read(master_, buffer.data(), buffer.size());
      for (ssize_t i = 0; i < n; ++i) {
        const std::uint8_t b = buffer[static_cast<std::size_t>(i)];
        host_byte_locked(b);
        if (powered_ && emulated_ns_ >= running_at_ns_) {
          to_board_.push_back(b);  // the bootloader's bytes are not the sketch's
        }
      }
    }
    if (!open_now && host_open_ && (pfd.revents & POLLIN) == 0) {
      host_open_ = false;
    }
  }

  const std::int64_t chunk_start = emulated_ns_;
  chunk_cycle_ = avr_->cycle;
  if (powered_ && chunk_start >= running_at_ns_) {
    feed_board_locked();
    const avr_cycle_count_t target = avr_->cycle + kChunkNs * kClockHz / 1'000'000'000;
    while (avr_->cycle < target) {
      const int state = avr_run(avr_);
      if (state == cpu_Done || state == cpu_Crashed) {
        throw std::runtime_error("the emulated AVR stopped (crashed or done)");
      }
    }
  }
  emulated_ns_ += kChunkNs;

  if (master_ >= 0 && host_open_ && !to_host_.empty()) {
    const ssize_t n = ::write(master_, to_host_.data(), to_host_.size());
    // What the pty cannot take is lost, as a USB-serial bridge's overflow is.
    (void)n;
  }
  to_host_.clear();

  while (plant_ns_ + kPlantStepNs <= emulated_ns_) {
    plant_ns_ += kPlantStepNs;
    rig_.advance(static_cast<double>(kPlantStepNs) * 1e-9, beam_command_rad_);
    if (!std::isnan(held_m_)) {
      rig_.place_ball(held_m_, rig_.model().state().angle_rad);
    }
    double fraction = std::clamp(rig_.measure().position_m / config_.plant.beam_length_m, 0.0, 1.0);
    // A bowed rail: the same ends, the middle off by `nonlinearity` of the span.
    fraction += options_.nonlinearity * 4.0 * fraction * (1.0 - fraction);
    if (options_.dropout_every_s > 0.0) {
      // A dropout starts in this step with probability step / every (splitmix64 of a counter).
      std::uint64_t z = (++dropout_draws_) * 0x9E3779B97F4A7C15ULL;
      z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
      z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
      z ^= z >> 31U;
      const double draw = static_cast<double>(z >> 11U) * 0x1.0p-53;
      if (draw < static_cast<double>(kPlantStepNs) * 1e-9 / options_.dropout_every_s) {
        dropout_until_ns_ =
            plant_ns_ + static_cast<std::int64_t>(std::llround(options_.dropout_s * 1e9));
      }
      if (plant_ns_ < dropout_until_ns_) {
        fraction = 0.0;  // the wiper off the track: the divider reads 0 V
      }
    }
    avr_raise_irq(adc0_, static_cast<std::uint32_t>(std::lround(fraction * 5000.0)));
  }
}

void EmulatedUno::host_byte_locked(std::uint8_t b) {
  // Enough of the protocol to count servo commands: an analog message to pin 9, or an extended
  // analog sysex (0x6F) for pin 9.
  if (host_sysex_) {
    if (b == 0xF7) {
      host_sysex_ = false;
    } else if (host_need_ == -1) {  // the sysex's command byte
      host_need_ = b == 0x6F ? -2 : 0;
    } else if (host_need_ == -2) {  // extended analog's pin
      if (b == 9) {
        ++servo_writes_;
      }
      host_need_ = 0;
    }
    return;
  }
  if ((b & 0x80) != 0) {
    host_command_ = b;
    host_need_ = 0;
    if (b == 0xF0) {
      host_sysex_ = true;
      host_need_ = -1;
    } else if ((b & 0xF0) == 0xE0 || (b & 0xF0) == 0x90 || b == 0xF4 || b == 0xF5) {
      host_need_ = 2;
    } else if ((b & 0xF0) == 0xC0 || (b & 0xF0) == 0xD0) {
      host_need_ = 1;
    }
    return;
  }
  if (host_need_ > 0 && --host_need_ == 0 && host_command_ == 0xE9) {
    ++servo_writes_;
  }
}

void EmulatedUno::board_byte_locked(std::uint8_t b) {
  if (board_sysex_) {
    board_sysex_ = b != 0xF7;
    return;
  }
  if ((b & 0x80) != 0) {
    board_command_ = b;
    board_need_ = 0;
    if (b == 0xF0) {
      board_sysex_ = true;
    } else if ((b & 0xF0) == 0xE0 || (b & 0xF0) == 0x90 || b == 0xF9) {
      board_need_ = 2;
    }
    return;
  }
  if (board_need_ > 0 && --board_need_ == 0 && board_command_ == 0xE0) {
    // The AVR's own time, to the cycle.
    const std::int64_t now = emulated_ns_ + static_cast<std::int64_t>((avr_->cycle - chunk_cycle_) *
                                                                      1'000'000'000ULL / kClockHz);
    if (last_report_ns_ >= 0) {
      const double ms = static_cast<double>(now - last_report_ns_) * 1e-6;
      ++intervals_.count;
      intervals_.sum_ms += ms;
      intervals_.min_ms = std::min(intervals_.min_ms, ms);
      intervals_.max_ms = std::max(intervals_.max_ms, ms);
    }
    last_report_ns_ = now;
    ++reports_;
    boot_recording_ = false;
  }
}

void EmulatedUno::on_uart_output(avr_irq_t* /*irq*/, std::uint32_t value, void* self) {
  auto* uno = static_cast<EmulatedUno*>(self);
  const auto b = static_cast<std::uint8_t>(value);
  if (uno->boot_recording_) {
    uno->boot_output_.push_back(b);
  }
  uno->board_byte_locked(b);
  if (uno->host_open_) {
    uno->to_host_.push_back(b);
    if (!uno->injected_inside_.empty() && uno->board_command_ == 0xE0 && uno->board_need_ == 1) {
      uno->to_host_.insert(uno->to_host_.end(), uno->injected_inside_.begin(),
                           uno->injected_inside_.end());
      uno->injected_inside_.clear();
    }
    if (!uno->injected_.empty() && uno->board_need_ == 0 && !uno->board_sysex_) {
      // Between the firmware's messages, where the fake puts them too.
      uno->to_host_.insert(uno->to_host_.end(), uno->injected_.begin(), uno->injected_.end());
      uno->injected_.clear();
    }
  }
}

void EmulatedUno::on_uart_xon(avr_irq_t* /*irq*/, std::uint32_t /*value*/, void* self) {
  auto* uno = static_cast<EmulatedUno*>(self);
  uno->xon_ = true;
  uno->feed_board_locked();
}

void EmulatedUno::feed_board_locked() {
  // Into the UART's receive FIFO while it has room (XOFF, raised from within, stops it).
  while (xon_ && !to_board_.empty()) {
    const std::uint8_t b = to_board_.front();
    to_board_.pop_front();
    avr_raise_irq(uart_in_, b);
  }
}

void EmulatedUno::on_uart_xoff(avr_irq_t* /*irq*/, std::uint32_t /*value*/, void* self) {
  static_cast<EmulatedUno*>(self)->xon_ = false;
}

void EmulatedUno::on_servo_pin(avr_irq_t* /*irq*/, std::uint32_t value, void* self) {
  auto* uno = static_cast<EmulatedUno*>(self);
  const bool high = value != 0;
  if (high && !uno->pin_high_) {
    uno->rise_cycle_ = uno->avr_->cycle;
  } else if (!high && uno->pin_high_ && uno->rise_cycle_ != 0) {
    const double us = static_cast<double>(uno->avr_->cycle - uno->rise_cycle_) * 1e6 / kClockHz;
    if (us > 100.0 && us < 3000.0) {  // a servo pulse, not the pin's use as a plain output
      // A pulse whose end met another interrupt (the UART's, millis()') runs a few µs long; a
      // servo's dead band ignores that. What it follows: the median of the last three.
      uno->recent_us_[static_cast<std::size_t>(uno->pulses_ % 3)] = us;
      auto sorted = uno->recent_us_;
      std::sort(sorted.begin(), sorted.end());
      uno->pulse_us_ = uno->pulses_ < 2 ? us : sorted[1];
      ++uno->pulses_;
      // The servo's dead band: a change of the pulse smaller than it moves nothing.
      if (uno->pulses_ == 1 ||
          std::abs(uno->pulse_us_ - uno->deadband_pulse_us_) >= uno->options_.deadband_us) {
        uno->deadband_pulse_us_ = uno->pulse_us_;
      }
      const double deg =
          180.0 * (uno->deadband_pulse_us_ - kPulseMinUs) / (kPulseMaxUs - kPulseMinUs);
      uno->horn_rad_ = uno->options_.linkage.beam_rad(deg);  // the horn's turn, in the beam's
      // The play between horn and beam: the beam follows only once the horn has taken it up.
      const double half_play_rad = 0.5 * uno->options_.backlash_deg * kPi / 180.0 /
                                   uno->options_.linkage.servo_deg_per_beam_deg;
      uno->beam_command_rad_ = std::clamp(uno->beam_command_rad_, uno->horn_rad_ - half_play_rad,
                                          uno->horn_rad_ + half_play_rad);
    }
  }
  uno->pin_high_ = high;
}

}  // namespace qbeam::test
