#include "plant/firmata/firmata.hpp"

namespace qbeam::daemon::firmata {
namespace {

constexpr std::uint8_t kHighBit = 0x80;
constexpr std::uint8_t kSevenBits = 0x7F;

Packet packet(std::initializer_list<std::uint8_t> bytes) {
  Packet out;
  for (const std::uint8_t b : bytes) {
    out.bytes[out.size++] = b;
  }
  return out;
}

std::uint8_t lsb(int value) { return static_cast<std::uint8_t>(value & kSevenBits); }
std::uint8_t msb(int value) { return static_cast<std::uint8_t>((value >> 7) & kSevenBits); }

}  // namespace

void Decoder::reset() {
  in_sysex_ = false;
  sysex_overflow_ = false;
  sysex_size_ = 0;
  command_ = 0;
  have_ = 0;
}

bool Decoder::push(std::uint8_t byte) {
  if (in_sysex_) {
    if (byte == kEndSysex) {
      in_sysex_ = false;
      if (sysex_overflow_) {
        ++counters_.oversized_sysex;
        return false;
      }
      if (sysex_size_ == 0) {
        ++counters_.partial_dropped;  // F0 F7: no command
        return false;
      }
      message_ = Message{};
      message_.kind = Message::Kind::kSysex;
      message_.sysex = std::span<const std::uint8_t>(sysex_.data(), sysex_size_);
      ++counters_.messages;
      return true;
    }
    if ((byte & kHighBit) != 0) {  // a command byte cuts the sysex short
      in_sysex_ = false;
      ++counters_.partial_dropped;
      return start(byte);
    }
    if (sysex_size_ < sysex_.size()) {
      sysex_[sysex_size_++] = byte;
    } else {
      sysex_overflow_ = true;
    }
    return false;
  }
  if ((byte & kHighBit) != 0) {
    if (command_ != 0) {
      ++counters_.partial_dropped;
      command_ = 0;
    }
    return start(byte);
  }
  if (command_ == 0) {
    ++counters_.stray_bytes;
    return false;
  }
  data_[have_++] = byte;
  return have_ == need_ && finish_channel_message();
}

bool Decoder::start(std::uint8_t byte) {
  if (byte == kStartSysex) {
    in_sysex_ = true;
    sysex_overflow_ = false;
    sysex_size_ = 0;
    return false;
  }
  const auto high = static_cast<std::uint8_t>(byte & 0xF0);
  if (high == kAnalogMessage || high == kDigitalMessage || byte == kReportVersion) {
    command_ = byte;
    need_ = 2;
    have_ = 0;
    return false;
  }
  ++counters_.stray_bytes;  // F7 outside a sysex, or a command the board does not send
  return false;
}

bool Decoder::finish_channel_message() {
  message_ = Message{};
  const auto high = static_cast<std::uint8_t>(command_ & 0xF0);
  if (command_ == kReportVersion) {
    message_.kind = Message::Kind::kVersion;
    message_.major = data_[0];
    message_.minor = data_[1];
  } else {
    message_.kind = high == kAnalogMessage ? Message::Kind::kAnalog : Message::Kind::kDigital;
    message_.channel = static_cast<std::uint8_t>(command_ & 0x0F);
    message_.value = static_cast<std::uint16_t>(data_[0] | (data_[1] << 7));
  }
  command_ = 0;
  have_ = 0;
  ++counters_.messages;
  return true;
}

Packet query_version() { return packet({kReportVersion}); }
Packet query_firmware() { return packet({kStartSysex, kReportFirmware, kEndSysex}); }
Packet query_capabilities() { return packet({kStartSysex, kCapabilityQuery, kEndSysex}); }
Packet query_analog_mapping() { return packet({kStartSysex, kAnalogMappingQuery, kEndSysex}); }

Packet set_pin_mode(int pin, std::uint8_t mode) {
  return packet({kSetPinMode, lsb(pin), static_cast<std::uint8_t>(mode & kSevenBits)});
}

Packet servo_config(int pin, int min_pulse_us, int max_pulse_us) {
  return packet({kStartSysex, kServoConfig, lsb(pin), lsb(min_pulse_us), msb(min_pulse_us),
                 lsb(max_pulse_us), msb(max_pulse_us), kEndSysex});
}

Packet sampling_interval(int interval_ms) {
  return packet({kStartSysex, kSamplingInterval, lsb(interval_ms), msb(interval_ms), kEndSysex});
}

Packet report_analog(int channel, bool on) {
  return packet({static_cast<std::uint8_t>(kReportAnalog | (channel & 0x0F)),
                 static_cast<std::uint8_t>(on ? 1 : 0)});
}

Packet analog_write(int pin, int value) {
  if (pin < 16) {
    return packet({static_cast<std::uint8_t>(kAnalogMessage | pin), lsb(value), msb(value)});
  }
  return packet({kStartSysex, kExtendedAnalog, lsb(pin), lsb(value), msb(value), kEndSysex});
}

std::uint32_t pin_modes(std::span<const std::uint8_t> data, int pin) {
  int current = 0;
  std::uint32_t modes = 0;
  for (std::size_t i = 0; i < data.size();) {
    if (data[i] == kNone) {
      if (current == pin) {
        return modes;
      }
      ++current;
      modes = 0;
      ++i;
      continue;
    }
    if (i + 1 >= data.size()) {
      break;  // a mode without its resolution: the list is cut short
    }
    if (data[i] < 32) {
      modes |= std::uint32_t{1} << data[i];
    }
    i += 2;
  }
  return 0;
}

int mode_resolution(std::span<const std::uint8_t> data, int pin, std::uint8_t mode) {
  int current = 0;
  for (std::size_t i = 0; i < data.size();) {
    if (data[i] == kNone) {
      ++current;
      ++i;
      continue;
    }
    if (i + 1 >= data.size()) {
      break;
    }
    if (current == pin && data[i] == mode) {
      return data[i + 1];
    }
    i += 2;
  }
  return 0;
}

int analog_channel_pin(std::span<const std::uint8_t> data, int channel) {
  for (std::size_t pin = 0; pin < data.size(); ++pin) {
    if (data[pin] == channel) {
      return static_cast<int>(pin);
    }
  }
  return -1;
}

}  // namespace qbeam::daemon::firmata
