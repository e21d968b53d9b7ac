#pragma once
/// @file The host's side of the Firmata 2.x protocol as StandardFirmata 2.4/2.5 speak it: a
/// streaming decoder of what the board sends and encoders of what the host sends.
/// @note Everything here is real-time safe: fixed buffers, no allocation, no exceptions.

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

namespace qbeam::daemon::firmata {

// Command bytes (the high bit set; the low nibble of the channel messages is the port or pin).
inline constexpr std::uint8_t kDigitalMessage = 0x90;
inline constexpr std::uint8_t kAnalogMessage = 0xE0;
inline constexpr std::uint8_t kReportAnalog = 0xC0;
inline constexpr std::uint8_t kReportDigital = 0xD0;
inline constexpr std::uint8_t kSetPinMode = 0xF4;
inline constexpr std::uint8_t kSetDigitalPinValue = 0xF5;
inline constexpr std::uint8_t kReportVersion = 0xF9;
inline constexpr std::uint8_t kSystemReset = 0xFF;
inline constexpr std::uint8_t kStartSysex = 0xF0;
inline constexpr std::uint8_t kEndSysex = 0xF7;

// Sysex commands.
inline constexpr std::uint8_t kAnalogMappingQuery = 0x69;
inline constexpr std::uint8_t kAnalogMappingResponse = 0x6A;
inline constexpr std::uint8_t kCapabilityQuery = 0x6B;
inline constexpr std::uint8_t kCapabilityResponse = 0x6C;
inline constexpr std::uint8_t kExtendedAnalog = 0x6F;
inline constexpr std::uint8_t kServoConfig = 0x70;
inline constexpr std::uint8_t kStringData = 0x71;
inline constexpr std::uint8_t kReportFirmware = 0x79;
inline constexpr std::uint8_t kSamplingInterval = 0x7A;

// Pin modes.
inline constexpr std::uint8_t kModeAnalog = 0x02;
inline constexpr std::uint8_t kModeServo = 0x04;
/// In a capability response, ends one pin's list of (mode, resolution) pairs; in an analog mapping
/// response, a pin without an analog channel.
inline constexpr std::uint8_t kNone = 0x7F;

/// One decoded message from the board.
struct Message {
  enum class Kind : std::uint8_t { kAnalog, kDigital, kVersion, kSysex };
  Kind kind = Kind::kAnalog;
  std::uint8_t channel = 0;  ///< analog channel or digital port
  std::uint16_t value = 0;   ///< 14 bits: analog value, digital port bits
  std::uint8_t major = 0;    ///< kVersion
  std::uint8_t minor = 0;    ///< kVersion
  /// kSysex: the command byte and its data, without F0 and F7; valid during the callback only.
  std::span<const std::uint8_t> sysex;
};

/// What the decoder dropped, and why.
struct DecoderCounters {
  std::uint64_t messages = 0;         ///< whole messages delivered
  std::uint64_t partial_dropped = 0;  ///< messages cut short by a new command byte
  std::uint64_t stray_bytes = 0;      ///< data bytes outside any message, unknown commands
  std::uint64_t oversized_sysex = 0;  ///< sysex messages beyond kMaxSysex, dropped whole
};

/// A streaming state machine over the board's bytes. Outside a sysex every byte with the high bit
/// set starts a new message (a half message is dropped and counted); a sysex runs to F7, capped at
/// kMaxSysex bytes. Any byte sequence is accepted: what cannot be a message is counted, the next
/// command byte resynchronises.
class Decoder {
 public:
  static constexpr std::size_t kMaxSysex = 512;

  /// Calls `on(const Message&)` for every complete message in `bytes`.
  template <class OnMessage>
  void feed(std::span<const std::uint8_t> bytes, OnMessage&& on) {
    for (const std::uint8_t byte : bytes) {
      if (push(byte)) {
        on(message_);
      }
    }
  }
  [[nodiscard]] const DecoderCounters& counters() const { return counters_; }
  /// Forgets a message in progress (after a reconnect).
  void reset();

 private:
  /// true when `byte` completed a message (in message_).
  bool push(std::uint8_t byte);
  bool start(std::uint8_t byte);
  bool finish_channel_message();

  std::array<std::uint8_t, kMaxSysex> sysex_{};
  std::size_t sysex_size_ = 0;
  bool in_sysex_ = false;
  bool sysex_overflow_ = false;
  std::uint8_t command_ = 0;  ///< 0: no message in progress
  std::uint8_t need_ = 0;     ///< data bytes the message still needs
  std::array<std::uint8_t, 2> data_{};
  std::uint8_t have_ = 0;
  Message message_;
  DecoderCounters counters_;
};

/// A message for the board, built in place.
struct Packet {
  std::array<std::uint8_t, 16> bytes{};
  std::size_t size = 0;
  [[nodiscard]] std::span<const std::uint8_t> view() const { return {bytes.data(), size}; }
};

Packet query_version();         ///< F9
Packet query_firmware();        ///< F0 79 F7
Packet query_capabilities();    ///< F0 6B F7
Packet query_analog_mapping();  ///< F0 69 F7
Packet set_pin_mode(int pin, std::uint8_t mode);
/// SERVO_CONFIG: the pulse range, µs.
Packet servo_config(int pin, int min_pulse_us, int max_pulse_us);
Packet sampling_interval(int interval_ms);
Packet report_analog(int channel, bool on);
/// ANALOG_MESSAGE for pins 0–15, EXTENDED_ANALOG beyond; `value` is 14 bits (a servo position:
/// degrees below 544, µs from 544 on).
Packet analog_write(int pin, int value);

/// The modes pin `pin` supports according to a capability response's data (after 6C): bit m set
/// for mode m (modes < 32). 0 when the response does not list the pin.
std::uint32_t pin_modes(std::span<const std::uint8_t> capability_data, int pin);
/// In a capability response, the resolution in bits of `mode` on `pin` (0: the pin lacks it).
int mode_resolution(std::span<const std::uint8_t> capability_data, int pin, std::uint8_t mode);
/// The pin an analog channel is on according to an analog mapping response's data (after 6A);
/// -1 when no pin has it.
int analog_channel_pin(std::span<const std::uint8_t> mapping_data, int channel);

}  // namespace qbeam::daemon::firmata
