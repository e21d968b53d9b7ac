#include "plant/firmata/handshake.hpp"

#include <array>
#include <nlohmann/json.hpp>
#include <span>

#include "common/clock.hpp"
#include "common/error.hpp"
#include "common/text_format.hpp"

namespace qbeam::daemon {
namespace {

constexpr std::size_t kReadChunk = 256;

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
  // An Uno's optiboot waits 1 s after the reset; StandardFirmata then blinks its version on the
  // LED (1.9 s) before it announces itself (measured on the emulated Uno).
  constexpr double kUnoBootS = 2.9;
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
      throw SerialError(
          port.path() + ": no Firmata " +
          std::string(version ? "firmware report" : "version report") + " within " +
          fixed(params.banner_timeout_s + params.reply_timeout_s, 2) +
          " s (is StandardFirmata flashed, at " + std::to_string(params.baud) + " baud?" +
          (params.banner_timeout_s < kUnoBootS
               ? std::string(" An Uno that resets on open announces itself ") +
                     fixed(kUnoBootS, 1) + " s later, after rig.banner_timeout_s (" +
                     fixed(params.banner_timeout_s, 1) + " s); each new attempt resets it again.)"
               : std::string(")")));
    }
  }

  std::uint32_t servo_modes = 0;
  std::vector<std::uint8_t> capability;
  bool capabilities = false;
  send(port, firmata::query_capabilities(), "the capability query");
  if (!read_messages(port, decoder, params.reply_timeout_s, stop, [&](const firmata::Message& m) {
        if (m.kind == firmata::Message::Kind::kSysex &&
            m.sysex[0] == firmata::kCapabilityResponse) {
          capabilities = true;
          servo_modes = firmata::pin_modes(m.sysex.subspan(1), params.servo_pin);
          capability.assign(m.sysex.begin() + 1, m.sysex.end());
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

  const int analog_bits =
      firmata::mode_resolution(capability, info.analog_pin, firmata::kModeAnalog);
  if (analog_bits > 0 && analog_bits <= 14) {
    info.analog_max = (1 << analog_bits) - 1;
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

}  // namespace qbeam::daemon
