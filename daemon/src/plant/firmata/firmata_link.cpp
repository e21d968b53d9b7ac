// The link side of FirmataPlant (never the loop's thread): the link thread that opens the port,
// meets the board and reconnects; calibration hand-over; the description and health.

#include <algorithm>
#include <array>
#include <cmath>
#include <nlohmann/json.hpp>

#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "plant/firmata/firmata_plant.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {

FirmataPlant::FirmataPlant(std::string path, const RigParams& params,
                           const ExperimentConfig& config, const Calibration& calibration)
    : path_(std::move(path)),
      params_(params),
      period_s_(config.learn.period_s),
      beam_length_m_(config.plant.beam_length_m),
      calibration_for_link_(calibration),
      calibration_(calibration),
      start_ns_(monotonic_ns()) {
  calibration_in_.write(calibration);
  calibration_version_ = calibration_in_.version();
  local_.servo_deg = calibration.servo_level_deg;
  counters_.write(local_);
}

FirmataPlant::~FirmataPlant() { release(); }

void FirmataPlant::release() {
  stop_.store(true);
  wake_.notify_all();
  link_thread_.reset();  // joins
  link_.store(kDown, std::memory_order_release);
  const MutexLock lock(mutex_);
  port_.reset();
}

void FirmataPlant::start(int fifo_priority) {
  rt::FifoThreadOptions options;
  options.name = "qbeam-serial";
  options.role = "serial link";
  options.priority = fifo_priority >= 1 && fifo_priority <= 99 ? fifo_priority : 0;
  link_thread_.emplace(options, [this] { link_main(); });
  if (!link_thread_->warning().empty()) {
    log(kLogWarning, "serial: " + link_thread_->warning());
  }
}

void FirmataPlant::link_main() {
  double backoff_s = params_.reconnect_min_s;
  MutexLock lock(mutex_);
  while (!stop_.load()) {
    if (link_.load(std::memory_order_acquire) == kUp) {
      receive(lock);
      continue;
    }
    if (port_) {  // the loop gave it up after a fault
      port_.reset();
      log(kLogWarning, "serial: " + path_ + " lost; reconnecting");
    }
    const Calibration calibration = calibration_for_link_;
    lock.unlock();
    std::unique_ptr<SerialPort> port;
    BoardInfo info;
    std::string error;
    try {
      port = open_serial_port(path_, params_.baud);
      info = firmata_handshake(*port, params_, calibration, stop_);
    } catch (const SerialError& e) {
      error = e.what();
      port.reset();
    }
    lock.lock();
    if (stop_.load()) {
      break;
    }
    if (!port) {
      ++failed_attempts_;
      if (error != last_error_ || backoff_s >= params_.reconnect_max_s) {
        log(kLogWarning, "serial: " + error + "; retrying in " + fixed(backoff_s, 2) + " s");
      }
      last_error_ = error;
      wake_.wait_for(lock.native(), std::chrono::duration<double>(backoff_s),
                     [this] { return stop_.load(); });
      backoff_s = std::min(2.0 * backoff_s, params_.reconnect_max_s);
      continue;
    }
    backoff_s = params_.reconnect_min_s;
    board_ = info;
    backend_ = std::string(port->backend());
    fallback_reason_ = port->fallback_reason();
    last_error_.clear();
    port_ = std::move(port);
    const double timeout_s =
        std::max(params_.sample_timeout_periods * period_s_, 3.0 * info.sampling_interval_s);
    sample_timeout_ns_.store(static_cast<std::int64_t>(timeout_s * 1e9), std::memory_order_relaxed);
    analog_max_.store(info.analog_max, std::memory_order_relaxed);
    generation_.fetch_add(1, std::memory_order_relaxed);
    rx_.clear();  // the loop pops only while the link is up, and it is not
    rx_end_.store(kRxOpen, std::memory_order_relaxed);
    link_.store(kUp, std::memory_order_release);
    connects_.fetch_add(1, std::memory_order_relaxed);
    log(kLogInfo, "serial: " + board_.firmware + " " + std::to_string(board_.firmware_major) + "." +
                      std::to_string(board_.firmware_minor) + " on " + port_->path() + " (" +
                      backend_ + (board_.banner ? "" : ", queried: no banner") + "), A" +
                      std::to_string(params_.analog_channel) + " every " +
                      std::to_string(std::lround(board_.sampling_interval_s * 1000)) +
                      " ms, servo D" + std::to_string(params_.servo_pin));
  }
}

void FirmataPlant::receive(MutexLock& lock) {
  constexpr std::size_t kChunk = 256;
  auto rx = rx_.producer();
  if (rx_end_.load(std::memory_order_relaxed) != kRxOpen || rx.room() < kChunk) {
    // The reads ended (the loop faults and gives the port back), or the loop has not taken what
    // came (it is stopped or starting): nothing is read until it has.
    wake_.wait_for(lock.native(), std::chrono::milliseconds(5));
    return;
  }
  SerialPort& port = *port_;  // only this thread replaces it
  // The port is read without the lock, which `lock` owns again before it returns; noexcept, so
  // that nothing leaves this scope with the mutex given back.
  mutex_.unlock();
  [&]() noexcept {
    std::array<std::uint8_t, kChunk> buffer{};
    IoResult r{IoStatus::kWouldBlock, 0, 0};
    if (port.wait_readable(0.02)) {
      r = port.read_some(buffer);
    }
    if (r.status == IoStatus::kOk) {
      for (std::size_t i = 0; i < r.bytes; ++i) {
        (void)rx.try_push(buffer[i]);  // room was checked: the loop only frees it
      }
    } else if (r.status != IoStatus::kWouldBlock) {
      rx_end_.store(r.status == IoStatus::kHangup ? kRxHangup : kRxError,
                    std::memory_order_release);
    }
  }();
  mutex_.lock();
}

bool FirmataPlant::drain_output(double timeout_s) {
  const MutexLock lock(mutex_);
  return link_.load(std::memory_order_acquire) == kUp && port_ && port_->drain(timeout_s);
}

void FirmataPlant::set_calibration(const Calibration& calibration) {
  {
    const MutexLock lock(calibration_writers_);
    calibration_in_.write(calibration);
  }
  const MutexLock lock(mutex_);
  calibration_for_link_ = calibration;  // the next handshake's servo range and level
}

LinkState FirmataPlant::link_state(std::uint8_t link) {
  return link == kUp ? LinkState::kUp : link == kDown ? LinkState::kDown : LinkState::kConnecting;
}

PlantHealth FirmataPlant::health() const {
  const RigCounters c = counters();
  PlantHealth h;
  h.link = link_state(link_.load(std::memory_order_acquire));
  h.has_sample = c.adc >= 0.0;
  h.sample_age_s = c.last_sample_ns > 0 ? seconds_since(c.last_sample_ns) : 0.0;
  h.samples = c.samples;
  h.serial_errors = c.serial_errors;
  h.decode_errors = c.decode_errors;
  h.connects = connects_.load(std::memory_order_relaxed);
  if (h.link != LinkState::kUp) {
    const MutexLock lock(mutex_);
    h.last_error = last_error_;
  }
  return h;
}

nlohmann::json FirmataPlant::describe() const {
  const RigCounters c = counters();
  const std::uint8_t link = link_.load(std::memory_order_acquire);
  const MutexLock lock(mutex_);
  nlohmann::json out{
      {"kind", "firmata"},
      {"serial", path_},
      {"link", kLinkStateNames[static_cast<std::size_t>(link_state(link))]},
      {"backend", backend_.empty() ? nlohmann::json(nullptr) : nlohmann::json(backend_)},
      {"connects", connects_.load(std::memory_order_relaxed)},
      {"failed_attempts", failed_attempts_},
      {"last_error", last_error_.empty() ? nlohmann::json(nullptr) : nlohmann::json(last_error_)},
      {"samples", c.samples},
      {"bytes_read", c.bytes_read},
      {"servo_writes", c.servo_writes},
      {"serial_errors", c.serial_errors},
      {"decode_errors", c.decode_errors},
      {"write_retries", c.write_retries},
      {"dropouts", c.dropouts},
      {"adc", c.adc >= 0.0 ? nlohmann::json(c.adc) : nlohmann::json(nullptr)},
      {"position_cm", c.position_m * kCmPerM},
      {"servo_deg", c.servo_deg},
      {"sample_age_ms",
       c.last_sample_ns > 0
           ? nlohmann::json(static_cast<double>(monotonic_ns() - c.last_sample_ns) / 1e6)
           : nlohmann::json(nullptr)},
      {"fault", c.fault == Fault::kNone
                    ? nlohmann::json(nullptr)
                    : nlohmann::json(kFaultNames[static_cast<std::size_t>(c.fault)])},
  };
  if (!fallback_reason_.empty()) {
    out["backend_reason"] = fallback_reason_;
  }
  if (connects_.load(std::memory_order_relaxed) > 0) {
    out["board"] = {{"firmware", board_.firmware},
                    {"firmware_version", std::to_string(board_.firmware_major) + "." +
                                             std::to_string(board_.firmware_minor)},
                    {"protocol_version", std::to_string(board_.protocol_major) + "." +
                                             std::to_string(board_.protocol_minor)},
                    {"announced", board_.banner},
                    {"analog_pin", board_.analog_pin},
                    {"sampling_interval_ms", board_.sampling_interval_s * 1000.0}};
  }
  return out;
}

}  // namespace qbeam::daemon
