// The loop side of FirmataPlant: read, write, faults. Real-time: no allocation, lock or log.
#include "plant/firmata/firmata_plant.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <ctime>

#include "common/clock.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

constexpr std::size_t kReadChunk = 256;
constexpr int kMaxReadsPerPeriod = 16;  ///< 4 KiB a period at most: more than 57600 baud brings

}  // namespace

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
  // How the reads ended is loaded before the bytes: every byte pushed before it is then there.
  const std::uint8_t end = rx_end_.load(std::memory_order_acquire);
  auto rx = rx_.consumer();
  std::array<std::uint8_t, kReadChunk> buffer{};
  bool emptied = false;
  for (int i = 0; i < kMaxReadsPerPeriod && !emptied; ++i) {
    std::size_t n = 0;
    for (; n < buffer.size(); ++n) {
      const auto byte = rx.try_pop();
      if (!byte) {
        emptied = true;
        break;
      }
      buffer[n] = *byte;
    }
    if (n == 0) {
      break;
    }
    local_.bytes_read += n;
    bool reset_seen = false;
    decoder_.feed(std::span<const std::uint8_t>(buffer.data(), n), [&](const firmata::Message& m) {
      if (m.kind == firmata::Message::Kind::kAnalog && m.channel == params_.analog_channel &&
          m.value > analog_max_.load(std::memory_order_relaxed)) {
        ++impossible_readings_;  // no converter reading: a message corrupted on the line
      } else if (m.kind == firmata::Message::Kind::kAnalog && m.channel == params_.analog_channel) {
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
  }
  if (fresh_) {
    last_sample_ns_ = now_ns;
    local_.last_sample_ns = now_ns;
  }
  if (end != kRxOpen && emptied) {
    ++local_.serial_errors;
    fail(end == kRxHangup ? Fault::kHangup : Fault::kSerialError, true);
  }
}

void FirmataPlant::check_sample(std::int64_t now_ns) {
  const double position_m = calibration_.position_m(local_.adc);
  // A wiper that loses contact for a few ms reads 0 V: a jump no ball makes keeps the last
  // reading taken, until it has lasted rig.dropout_hold_s (then it is where the ball is, or a
  // broken wire, for the range check to judge).
  if (taken_ns_ != 0 && params_.dropout_jump_m > 0.0 &&
      std::abs(position_m - local_.position_m) > params_.dropout_jump_m &&
      static_cast<double>(now_ns - taken_ns_) * 1e-9 <= params_.dropout_hold_s) {
    ++local_.dropouts;
    return;
  }
  taken_ns_ = now_ns;
  local_.position_m = position_m;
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
      taken_ns_ = 0;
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
  local_.decode_errors =
      d.partial_dropped + d.stray_bytes + d.oversized_sysex + impossible_readings_;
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

}  // namespace qbeam::daemon
