// libFuzzer: the bytes a serial line brings (the board, a wrong baud rate, line noise). Whole or
// split at every byte, the decoder must deliver the same messages, each well formed.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "plant/firmata/firmata.hpp"

namespace {

struct Record {
  std::vector<std::uint8_t> bytes;
  void add(const qbeam::daemon::firmata::Message& m) {
    using Kind = qbeam::daemon::firmata::Message::Kind;
    if (m.value >= 1U << 14 || m.channel > 15 || m.major > 127 || m.minor > 127) {
      __builtin_trap();
    }
    if (m.kind == Kind::kSysex &&
        (m.sysex.empty() || m.sysex.size() > qbeam::daemon::firmata::Decoder::kMaxSysex)) {
      __builtin_trap();
    }
    for (const std::uint8_t b : m.sysex) {
      if (b >= 0x80) {
        __builtin_trap();  // data bytes only
      }
    }
    bytes.push_back(static_cast<std::uint8_t>(m.kind));
    bytes.push_back(m.channel);
    bytes.push_back(static_cast<std::uint8_t>(m.value & 0xFF));
    bytes.push_back(static_cast<std::uint8_t>(m.value >> 8));
    bytes.push_back(m.major);
    bytes.push_back(m.minor);
    bytes.insert(bytes.end(), m.sysex.begin(), m.sysex.end());
    bytes.push_back(0xFF);
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> input(data, size);
  qbeam::daemon::firmata::Decoder whole;
  Record a;
  whole.feed(input, [&](const auto& m) { a.add(m); });
  qbeam::daemon::firmata::Decoder split;
  Record b;
  for (std::size_t i = 0; i < size; ++i) {
    split.feed(input.subspan(i, 1), [&](const auto& m) { b.add(m); });
  }
  const auto& c = whole.counters();
  const auto& d = split.counters();
  if (a.bytes != b.bytes || c.messages != d.messages || c.partial_dropped != d.partial_dropped ||
      c.stray_bytes != d.stray_bytes || c.oversized_sysex != d.oversized_sysex) {
    __builtin_trap();
  }
  return 0;
}
