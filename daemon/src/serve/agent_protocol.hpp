#pragma once
/// @file The agent socket's frames (docs/AGENTS.md, "The socket"): one frame per SOCK_SEQPACKET
/// message, little-endian, no padding, each starting with the magic, its type and the version.
/// python/qbeam/protocol.py is the same table in Python's struct notation.

#include <array>
#include <cstdint>
#include <cstring>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace qbeam::daemon::agent {

inline constexpr std::uint32_t kMagic = 0x31414251;  // "QBA1"
inline constexpr std::uint16_t kVersion = 1;

enum class FrameType : std::uint16_t {
  kHello = 1,  ///< agent → daemon, first: clock, rules (settle, end stops), episode length, token
  kWelcome = 2,      ///< daemon → agent: the loop's period, the beam, the action limit, the rules
  kError = 3,        ///< daemon → agent: an HTTP-like code and the sentence saying what was wrong
  kReset = 4,        ///< agent → daemon: a new episode (seed, start)
  kAct = 5,          ///< agent → daemon: the angle answering an observation
  kObservation = 6,  ///< daemon → agent
  kBye = 7,          ///< agent → daemon: leaving (the fallback takes the ball)
};

/// Each frame's size in bytes, header included.
inline constexpr std::size_t kHeaderSize = 8;
inline constexpr std::size_t kTokenSize = 128;
inline constexpr std::size_t kHelloSize = kHeaderSize + 8 + kTokenSize;
inline constexpr std::size_t kWelcomeSize =
    kHeaderSize + std::size_t{8} * 8 + std::size_t{3} * 4 + 4;
inline constexpr std::size_t kErrorMessageSize = 240;
inline constexpr std::size_t kErrorSize = kHeaderSize + 8 + kErrorMessageSize;
inline constexpr std::size_t kResetSize = kHeaderSize + 16;
inline constexpr std::size_t kActSize = kHeaderSize + 16;
inline constexpr std::size_t kObservationSize = kHeaderSize + std::size_t{3} * 8 +
                                                std::size_t{5} * 8 + std::size_t{2} * 4 +
                                                std::size_t{3} * 8 + 4 + 4;
inline constexpr std::size_t kByeSize = kHeaderSize;
inline constexpr std::size_t kLargestFrame = kErrorSize;

/// Writes fields in order at increasing offsets.
class FrameWriter {
 public:
  explicit FrameWriter(FrameType type) {
    put(kMagic);
    put(static_cast<std::uint16_t>(type));
    put(kVersion);
  }
  template <class T>
  FrameWriter& put(T value) {
    std::memcpy(bytes_.data() + size_, &value, sizeof value);
    size_ += sizeof value;
    return *this;
  }
  /// `text` in `width` bytes, NUL-padded (cut to width − 1).
  FrameWriter& put_text(std::string_view text, std::size_t width) {
    const std::size_t n = std::min(text.size(), width - 1);
    std::memcpy(bytes_.data() + size_, text.data(), n);
    std::memset(bytes_.data() + size_ + n, 0, width - n);
    size_ += width;
    return *this;
  }
  [[nodiscard]] std::span<const unsigned char> bytes() const { return {bytes_.data(), size_}; }

 private:
  std::array<unsigned char, kLargestFrame> bytes_{};
  std::size_t size_ = 0;
};

/// Reads fields in order; the caller has checked the frame's size.
class FrameReader {
 public:
  explicit FrameReader(std::span<const unsigned char> bytes) : bytes_(bytes) {}
  template <class T>
  T get() {
    T value{};
    std::memcpy(&value, bytes_.data() + at_, sizeof value);
    at_ += sizeof value;
    return value;
  }
  std::string get_text(std::size_t width) {
    const auto* begin = reinterpret_cast<const char*>(bytes_.data() + at_);  // NOLINT: bytes
    at_ += width;
    return {begin, strnlen(begin, width)};
  }

 private:
  std::span<const unsigned char> bytes_;
  std::size_t at_ = 0;
};

/// The frame's type when its header is this protocol's and its size is that type's; otherwise
/// the sentence saying what is wrong.
struct Header {
  std::optional<FrameType> type;
  std::string error;
};
inline Header read_header(std::span<const unsigned char> frame) {
  if (frame.size() < kHeaderSize) {
    return {std::nullopt, "a frame of " + std::to_string(frame.size()) +
                              " bytes: every frame starts with an 8-byte header"};
  }
  FrameReader r(frame);
  const auto magic = r.get<std::uint32_t>();
  const auto type = r.get<std::uint16_t>();
  const auto version = r.get<std::uint16_t>();
  if (magic != kMagic) {
    return {std::nullopt, "not a qbeam agent frame (magic " + std::to_string(magic) + ")"};
  }
  if (version != kVersion) {
    return {std::nullopt, "protocol version " + std::to_string(version) + "; this daemon speaks " +
                              std::to_string(kVersion)};
  }
  std::size_t want = 0;
  switch (static_cast<FrameType>(type)) {
    case FrameType::kHello:
      want = kHelloSize;
      break;
    case FrameType::kReset:
      want = kResetSize;
      break;
    case FrameType::kAct:
      want = kActSize;
      break;
    case FrameType::kBye:
      want = kByeSize;
      break;
    default:
      return {std::nullopt, "frame type " + std::to_string(type) +
                                " is not one an agent sends (hello 1, reset 4, act 5, bye 7)"};
  }
  if (frame.size() != want) {
    return {std::nullopt, "frame type " + std::to_string(type) + " has " +
                              std::to_string(frame.size()) + " bytes, not " + std::to_string(want)};
  }
  return {static_cast<FrameType>(type), {}};
}

}  // namespace qbeam::daemon::agent
