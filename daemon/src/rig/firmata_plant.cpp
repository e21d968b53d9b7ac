#include "rig/firmata_plant.hpp"

#include <algorithm>
#include <cmath>
#include <ctime>

#include "log.hpp"
#include "text_format.hpp"

namespace qbeam::daemon {
namespace {

#define QBEAM_BIND_RIG(...) QBEAM_PARAM_BIND(RigParams, , "rig.", __VA_ARGS__)
const std::vector<ParamBinding<RigParams>> kRigBindings{QBEAM_RIG_PARAMS(QBEAM_BIND_RIG)};
const ParamTable<RigParams> kRigTable{kRigBindings};

constexpr double kCmPerM = 100.0;
constexpr std::size_t kReadChunk = 256;
constexpr int kMaxReadsPerPeriod = 16;  ///< 4 KiB a period at most: more than 57600 baud brings

std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

double seconds_since(std::int64_t start_ns) {
  return static_cast<double>(monotonic_ns() - start_ns) * 1e-9;
}

void send(SerialPort& port, const firmata::Packet& packet, const char* what) {
  if (!port.write_all(packet.view(), 1.0)) {
    throw SerialError(port.path() + ": cannot send " + what);
  }
}

std::string firmware_name(std::span<const std::uint8_t> sysex) {
  // 79 major minor, then the name as 7-bit pairs (LSB, MSB).
  std::string name;
  for (std::size_t i = 3; i + 1 < sysex.size(); i += 2) {
    name.push_back(static_cast<char>(sysex[i] | (sysex[i + 1] << 7)));
  }
  return name;
}

}  // namespace

const ParamTable<RigParams>& rig_params() { return kRigTable; }

bool read_messages(SerialPort& port, firmata::Decoder& decoder, double timeout_s,
                   const std::atomic<bool>& stop,
                   const std::function<bool(const firmata::Message&)>& done) {
  const std::int64_t started = monotonic_ns();
  std::array<std::uint8_t, kReadChunk> buffer{};
  bool finished = false;
  while (!finished && !stop.load(std::memory_order_relaxed)) {
    const double left = timeout_s - seconds_since(started);
    if (left <= 0.0) {
      return false;
    }
    if (!port.wait_readable(std::min(left, 0.05))) {
      continue;
    }
    const IoResult r = port.read_some(buffer);
    if (r.status == IoStatus::kHangup || r.status == IoStatus::kError) {
      throw SerialError(port.path() + ": the port failed" +
                        (r.error != 0 ? std::string(" (") + std::strerror(r.error) + ")" : ""));
    }
    if (r.status == IoStatus::kOk) {
      decoder.feed(std::span<const std::uint8_t>(buffer.data(), r.bytes),
                   [&](const firmata::Message& m) { finished = finished || done(m); });
    }
  }
  return finished;
}

BoardInfo firmata_handshake(SerialPort& port, const RigParams& params,
                            const Calibration& calibration, const std::atomic<bool>& stop) {
  firmata::Decoder decoder;
  BoardInfo info;
  bool version = false;
  bool firmware = false;
  auto banner = [&](const firmata::Message& m) {
    if (m.kind == firmata::Message::Kind::kVersion) {
      version = true;
      info.protocol_major = m.major;
      info.protocol_minor = m.minor;
    } else if (m.kind == firmata::Message::Kind::kSysex && m.sysex[0] == firmata::kReportFirmware &&
               m.sysex.size() >= 3) {
      firmware = true;
      info.firmware_major = m.sysex[1];
      info.firmware_minor = m.sysex[2];
      info.firmware = firmware_name(m.sysex);
    }
    return version && firmware;
  };
  // Opening the port reset the Uno; StandardFirmata announces itself 2–3 s later.
  info.banner = read_messages(port, decoder, params.banner_timeout_s, stop, banner);
  if (!info.banner) {
    if (stop.load()) {
      throw SerialError(port.path() + ": stopped");
    }
    // A board that did not reset (or a banner lost in its boot): ask.
    send(port, firmata::query_version(), "the version query");
    send(port, firmata::query_firmware(), "the firmware query");
    if (!read_messages(port, decoder, params.reply_timeout_s, stop, banner)) {
      throw SerialError(port.path() + ": no Firmata " +
                        std::string(version ? "firmware report" : "version report") + " within " +
                        fixed(params.banner_timeout_s + params.reply_timeout_s, 2) +
                        " s (is StandardFirmata flashed, at " + std::to_string(params.baud) +
                        " baud?)");
    }
  }

  std::uint32_t servo_modes = 0;
  bool capabilities = false;
  send(port, firmata::query_capabilities(), "the capability query");
  if (!read_messages(port, decoder, params.reply_timeout_s, stop, [&](const firmata::Message& m) {
        if (m.kind == firmata::Message::Kind::kSysex &&
            m.sysex[0] == firmata::kCapabilityResponse) {
          capabilities = true;
          servo_modes = firmata::pin_modes(m.sysex.subspan(1), params.servo_pin);
        }
        return capabilities;
      })) {
    throw SerialError(port.path() + ": no capability response");
  }
  if ((servo_modes & (1U << firmata::kModeServo)) == 0) {
    throw SerialError(port.path() + ": the board says pin D" + std::to_string(params.servo_pin) +
                      " cannot drive a servo (rig.servo_pin)");
  }
  bool mapping = false;
  send(port, firmata::query_analog_mapping(), "the analog mapping query");
  if (!read_messages(port, decoder, params.reply_timeout_s, stop, [&](const firmata::Message& m) {
        if (m.kind == firmata::Message::Kind::kSysex &&
            m.sysex[0] == firmata::kAnalogMappingResponse) {
          mapping = true;
          info.analog_pin = firmata::analog_channel_pin(m.sysex.subspan(1), params.analog_channel);
        }
        return mapping;
      })) {
    throw SerialError(port.path() + ": no analog mapping response");
  }
  if (info.analog_pin < 0) {
    throw SerialError(port.path() + ": the board has no analog input A" +
                      std::to_string(params.analog_channel) + " (rig.analog_channel)");
  }

  // 2.4 never samples faster than every 10 ms; 2.5 every 1 ms.
  const int requested_ms = static_cast<int>(std::lround(params.sampling_interval_s * 1000.0));
  const bool v25 =
      info.firmware_major > 2 || (info.firmware_major == 2 && info.firmware_minor >= 5);
  const int minimum_ms = v25 ? 1 : 10;
  info.sampling_interval_s = std::max(requested_ms, minimum_ms) / 1000.0;
  const int level = calibration.servo_wire_value(calibration.servo_deg(0.0));
  // Less than the Uno's 64-byte receive buffer in all.
  send(port, firmata::set_pin_mode(info.analog_pin, firmata::kModeAnalog), "the analog pin mode");
  send(port, firmata::set_pin_mode(params.servo_pin, firmata::kModeServo), "the servo pin mode");
  send(port,
       firmata::servo_config(params.servo_pin,
                             static_cast<int>(std::lround(calibration.pulse_min_us)),
                             static_cast<int>(std::lround(calibration.pulse_max_us))),
       "the servo configuration");
  send(port, firmata::analog_write(params.servo_pin, level), "the level beam");
  send(port, firmata::sampling_interval(std::max(requested_ms, minimum_ms)),
       "the sampling interval");
  send(port, firmata::report_analog(params.analog_channel, true), "the analog report request");
  if (!read_messages(port, decoder, params.reply_timeout_s + 10 * info.sampling_interval_s, stop,
                     [&](const firmata::Message& m) {
                       return m.kind == firmata::Message::Kind::kAnalog &&
                              m.channel == params.analog_channel;
                     })) {
    throw SerialError(port.path() + ": no analog reports from A" +
                      std::to_string(params.analog_channel));
  }
  return info;
}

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

FirmataPlant::~FirmataPlant() {
  stop_.store(true);
  wake_.notify_all();
  if (link_thread_.joinable()) {
    link_thread_.join();
  }
}

void FirmataPlant::start() {
  link_thread_ = std::thread([this] { link_main(); });
}

void FirmataPlant::link_main() {
  double backoff_s = params_.reconnect_min_s;
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_.load()) {
    if (link_.load(std::memory_order_acquire) == kUp) {
      wake_.wait_for(lock, std::chrono::milliseconds(20));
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
      wake_.wait_for(lock, std::chrono::duration<double>(backoff_s),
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
    generation_.fetch_add(1, std::memory_order_relaxed);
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

bool FirmataPlant::ready() const {
  return fault_ == Fault::kNone && link_.load(std::memory_order_acquire) == kUp &&
         generation_.load(std::memory_order_relaxed) == seen_generation_ && local_.adc >= 0.0;
}

void FirmataPlant::fail(Fault fault, bool link_lost) {
  if (fault_ == Fault::kNone) {
    fault_ = fault;
    local_.fault = fault;
  }
  if (link_lost) {
    link_.store(kDown, std::memory_order_release);  // the port is the link thread's again
  }
}

void FirmataPlant::drain(std::int64_t now_ns) {
  std::array<std::uint8_t, kReadChunk> buffer{};
  for (int i = 0; i < kMaxReadsPerPeriod; ++i) {
    const IoResult r = port_->read_some(buffer);
    if (r.status == IoStatus::kWouldBlock) {
      break;
    }
    if (r.status != IoStatus::kOk) {
      ++local_.serial_errors;
      fail(r.status == IoStatus::kHangup ? Fault::kHangup : Fault::kSerialError, true);
      return;
    }
    local_.bytes_read += r.bytes;
    bool reset_seen = false;
    decoder_.feed(
        std::span<const std::uint8_t>(buffer.data(), r.bytes), [&](const firmata::Message& m) {
          if (m.kind == firmata::Message::Kind::kAnalog && m.channel == params_.analog_channel) {
            local_.adc = m.value;
            fresh_ = true;
            ++local_.samples;
          } else if (m.kind == firmata::Message::Kind::kVersion) {
            reset_seen = true;  // the banner again: the board rebooted
          }
        });
    if (reset_seen) {
      fail(Fault::kBoardReset, true);
      return;
    }
    if (r.bytes < buffer.size()) {
      break;
    }
  }
  if (fresh_) {
    last_sample_ns_ = now_ns;
    local_.last_sample_ns = now_ns;
  }
}

void FirmataPlant::check_sample(std::int64_t now_ns) {
  local_.position_m = calibration_.position_m(local_.adc);
  const double margin = params_.range_margin_m;
  if (local_.position_m < -margin || local_.position_m > beam_length_m_ + margin) {
    fail(Fault::kOutOfRange, false);
  }
  // Stuck: not one step of the ADC while the beam was tilted both ways (a rolling ball moves).
  if (local_.adc != stuck_adc_) {
    stuck_adc_ = local_.adc;
    stuck_since_ns_ = now_ns;
    stuck_min_rad_ = stuck_max_rad_ = commanded_rad_;
    return;
  }
  stuck_min_rad_ = std::min(stuck_min_rad_, commanded_rad_);
  stuck_max_rad_ = std::max(stuck_max_rad_, commanded_rad_);
  if (params_.stuck_s > 0.0 &&
      static_cast<double>(now_ns - stuck_since_ns_) * 1e-9 >= params_.stuck_s &&
      stuck_min_rad_ <= -params_.stuck_tilt_rad && stuck_max_rad_ >= params_.stuck_tilt_rad) {
    fail(Fault::kStuckSensor, false);
  }
}

Measurement FirmataPlant::read() {
  const std::int64_t now = monotonic_ns();
  if (calibration_in_.version() != calibration_version_) {
    if (auto c = calibration_in_.try_read(4)) {
      calibration_ = *c;
      calibration_version_ = calibration_in_.version();
      last_written_ = -1;  // the level may have moved
    }
  }
  fresh_ = false;
  if (link_.load(std::memory_order_acquire) == kUp) {
    const std::uint64_t generation = generation_.load(std::memory_order_relaxed);
    if (generation != seen_generation_) {  // a new connection: start clean
      seen_generation_ = generation;
      decoder_.reset();
      last_sample_ns_ = now;
      last_written_ = -1;
      local_.adc = -1.0;
    }
    drain(now);
    if (link_.load(std::memory_order_relaxed) == kUp &&
        now - last_sample_ns_ > sample_timeout_ns_.load(std::memory_order_relaxed)) {
      fail(Fault::kNoSample, true);
    }
  }
  if (fresh_) {
    check_sample(now);
  }
  const firmata::DecoderCounters& d = decoder_.counters();
  local_.decode_errors = d.partial_dropped + d.stray_bytes + d.oversized_sysex;
  counters_.write(local_);
  return Measurement{static_cast<double>(now - start_ns_) * 1e-9, local_.position_m};
}

void FirmataPlant::write(double angle_rad) {
  commanded_rad_ = angle_rad;
  delivered_ = false;
  if (link_.load(std::memory_order_acquire) != kUp ||
      generation_.load(std::memory_order_relaxed) != seen_generation_) {
    return;
  }
  const double servo_deg = calibration_.servo_deg(angle_rad);
  const int value = calibration_.servo_wire_value(servo_deg);
  if (value == last_written_) {
    delivered_ = true;
    return;  // the servo holds its last command
  }
  const firmata::Packet packet = firmata::analog_write(params_.servo_pin, value);
  const IoResult r = port_->write_some(packet.view());
  if (r.status == IoStatus::kOk && r.bytes == packet.size) {
    delivered_ = true;
    last_written_ = value;
    local_.servo_deg = servo_deg;
    ++local_.servo_writes;
  } else if (r.status == IoStatus::kOk || r.status == IoStatus::kWouldBlock) {
    ++local_.write_retries;  // a cut message is dropped by the board's parser; sent again next
  } else {
    ++local_.serial_errors;
    fail(r.status == IoStatus::kHangup ? Fault::kHangup : Fault::kSerialError, true);
  }
}

bool FirmataPlant::drain_output(double timeout_s) {
  const std::lock_guard<std::mutex> lock(mutex_);
  return link_.load(std::memory_order_acquire) == kUp && port_ && port_->drain(timeout_s);
}

bool FirmataPlant::reset_fault() {
  if (link_.load(std::memory_order_acquire) != kUp) {
    return false;
  }
  const std::int64_t now = monotonic_ns();
  fault_ = Fault::kNone;
  local_.fault = Fault::kNone;
  stuck_since_ns_ = now;
  stuck_min_rad_ = stuck_max_rad_ = commanded_rad_;
  return true;
}

void FirmataPlant::set_calibration(const Calibration& calibration) {
  {
    const std::lock_guard<std::mutex> lock(calibration_writers_);
    calibration_in_.write(calibration);
  }
  const std::lock_guard<std::mutex> lock(mutex_);
  calibration_for_link_ = calibration;  // the next handshake's servo range and level
}

nlohmann::json FirmataPlant::describe() const {
  const RigCounters c = counters();
  const std::uint8_t link = link_.load(std::memory_order_acquire);
  const std::lock_guard<std::mutex> lock(mutex_);
  nlohmann::json out{
      {"kind", "firmata"},
      {"serial", path_},
      {"link", link == kUp     ? "up"
               : link == kDown ? "down"
                               : "connecting"},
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
