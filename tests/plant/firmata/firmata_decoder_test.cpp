// The Firmata decoder and encoders: whole messages, resynchronisation after garbage, sysex caps.
#include <gtest/gtest.h>

#include <vector>

#include "plant/firmata/firmata.hpp"

namespace qbeam::daemon::firmata {
namespace {

struct Seen {
  std::vector<Message::Kind> kinds;
  std::vector<int> values;
  std::vector<std::vector<std::uint8_t>> sysex;
};

Seen decode(Decoder& decoder, const std::vector<std::uint8_t>& bytes) {
  Seen seen;
  decoder.feed(bytes, [&](const Message& m) {
    seen.kinds.push_back(m.kind);
    seen.values.push_back(m.kind == Message::Kind::kVersion ? m.major * 10 + m.minor
                                                            : m.channel * 100000 + m.value);
    seen.sysex.emplace_back(m.sysex.begin(), m.sysex.end());
  });
  return seen;
}

TEST(FirmataDecoder, DecodesTheBoardsMessages) {
  Decoder d;
  // Version 2.5, firmware "AB" 2.5, A0 = 1023, A2 = 5, digital port 1 = 0x81.
  const Seen s = decode(d, {0xF9, 2,    5,    0xF0, 0x79, 2, 5, 'A',  0,    'B', 0,
                            0xF7, 0xE0, 0x7F, 0x07, 0xE2, 5, 0, 0x91, 0x01, 0x01});
  ASSERT_EQ(s.kinds.size(), 5U);
  EXPECT_EQ(s.kinds[0], Message::Kind::kVersion);
  EXPECT_EQ(s.values[0], 25);
  EXPECT_EQ(s.kinds[1], Message::Kind::kSysex);
  EXPECT_EQ(s.sysex[1], (std::vector<std::uint8_t>{0x79, 2, 5, 'A', 0, 'B', 0}));
  EXPECT_EQ(s.values[2], 1023);
  EXPECT_EQ(s.values[3], 200005);
  EXPECT_EQ(s.kinds[4], Message::Kind::kDigital);
  EXPECT_EQ(s.values[4], 100000 + 0x81);
  EXPECT_EQ(d.counters().messages, 5U);
  EXPECT_EQ(d.counters().partial_dropped + d.counters().stray_bytes, 0U);
}

TEST(FirmataDecoder, ResynchronisesLosingOnlyTheBrokenMessage) {
  Decoder d;
  // stray data byte; a report cut short by the next report; a sysex cut by a report; a lone F7.
  const Seen s = decode(d, {0x42, 0xE0, 0x10, 0xE0, 0x11, 0x02, 0xF0, 0x79, 0x01, 0xE0, 0x12, 0x03,
                            0xF7, 0xE0, 0x13, 0x04});
  ASSERT_EQ(s.kinds.size(), 3U);
  EXPECT_EQ(s.values[0], 0x11 | (0x02 << 7));
  EXPECT_EQ(s.values[1], 0x12 | (0x03 << 7));
  EXPECT_EQ(s.values[2], 0x13 | (0x04 << 7));
  EXPECT_EQ(d.counters().stray_bytes, 2U);      // 0x42 and the F7 outside a sysex
  EXPECT_EQ(d.counters().partial_dropped, 2U);  // the cut report and the cut sysex
}

TEST(FirmataDecoder, DropsAnOversizedSysexWholeAndCarriesOn) {
  Decoder d;
  std::vector<std::uint8_t> bytes{0xF0, 0x71};
  bytes.insert(bytes.end(), Decoder::kMaxSysex + 10, 'x');
  bytes.insert(bytes.end(), {0xF7, 0xE0, 0x01, 0x00});
  const Seen s = decode(d, bytes);
  ASSERT_EQ(s.kinds.size(), 1U);
  EXPECT_EQ(s.kinds[0], Message::Kind::kAnalog);
  EXPECT_EQ(d.counters().oversized_sysex, 1U);
}

TEST(FirmataDecoder, MessagesSplitAcrossReadsAreWhole) {
  Decoder d;
  const std::vector<std::uint8_t> all{0xE0, 0x7F, 0x07, 0xF0, 0x6A, 0x7F, 0x00, 0xF7};
  int analog = 0;
  int sysex = 0;
  for (const std::uint8_t b : all) {
    d.feed(std::span<const std::uint8_t>(&b, 1), [&](const Message& m) {
      analog += m.kind == Message::Kind::kAnalog && m.value == 1023 ? 1 : 0;
      sysex += m.kind == Message::Kind::kSysex && m.sysex.size() == 3 ? 1 : 0;
    });
  }
  EXPECT_EQ(analog, 1);
  EXPECT_EQ(sysex, 1);
}

TEST(FirmataEncoders, BuildTheHostsMessages) {
  auto bytes = [](const Packet& p) {
    return std::vector<std::uint8_t>(p.view().begin(), p.view().end());
  };
  EXPECT_EQ(bytes(set_pin_mode(9, kModeServo)), (std::vector<std::uint8_t>{0xF4, 9, 4}));
  EXPECT_EQ(bytes(servo_config(9, 544, 2400)),
            (std::vector<std::uint8_t>{0xF0, 0x70, 9, 544 & 0x7F, 544 >> 7, 2400 & 0x7F, 2400 >> 7,
                                       0xF7}));
  EXPECT_EQ(bytes(sampling_interval(10)), (std::vector<std::uint8_t>{0xF0, 0x7A, 10, 0, 0xF7}));
  EXPECT_EQ(bytes(report_analog(0, true)), (std::vector<std::uint8_t>{0xC0, 1}));
  EXPECT_EQ(bytes(analog_write(9, 1472)),
            (std::vector<std::uint8_t>{0xE9, 1472 & 0x7F, 1472 >> 7}));
  EXPECT_EQ(bytes(analog_write(20, 90)), (std::vector<std::uint8_t>{0xF0, 0x6F, 20, 90, 0, 0xF7}));
  EXPECT_EQ(bytes(query_version()), (std::vector<std::uint8_t>{0xF9}));
}

TEST(FirmataCapabilities, FindsModesAndAnalogPins) {
  // pin 0: digital in/out; pin 1: servo and analog; pin 2: nothing listed.
  const std::vector<std::uint8_t> caps{0x00, 0x01, 0x01, 0x01, 0x7F, 0x04,
                                       0x0E, 0x02, 0x0A, 0x7F, 0x7F};
  EXPECT_EQ(pin_modes(caps, 0), 0b11U);
  EXPECT_EQ(pin_modes(caps, 1), (1U << kModeServo) | (1U << kModeAnalog));
  EXPECT_EQ(pin_modes(caps, 2), 0U);
  EXPECT_EQ(pin_modes(caps, 9), 0U);
  EXPECT_EQ(mode_resolution(caps, 1, kModeAnalog), 10);
  EXPECT_EQ(mode_resolution(caps, 1, kModeServo), 14);
  EXPECT_EQ(mode_resolution(caps, 0, kModeAnalog), 0);
  EXPECT_EQ(mode_resolution(caps, 9, kModeAnalog), 0);
  const std::vector<std::uint8_t> mapping{0x7F, 0x7F, 0x00, 0x01};
  EXPECT_EQ(analog_channel_pin(mapping, 0), 2);
  EXPECT_EQ(analog_channel_pin(mapping, 1), 3);
  EXPECT_EQ(analog_channel_pin(mapping, 5), -1);
}

}  // namespace
}  // namespace qbeam::daemon::firmata
