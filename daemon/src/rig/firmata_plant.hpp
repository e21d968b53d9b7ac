#pragma once
/// @file The rig: an Arduino Uno with stock StandardFirmata over a serial port. The loop reads
/// and writes the port without blocking; opening it, the handshake and reconnects run on a link
/// thread of their own.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "plant.hpp"
#include "qbeam/core/params.hpp"
#include "rig/calibration.hpp"
#include "rig/firmata.hpp"
#include "rig/serial_port.hpp"
#include "rt/seqlock.hpp"

namespace qbeam::daemon {

// clang-format off
#define QBEAM_RIG_PARAMS(X) \
  X(int, baud, "baud", "", 1.0, 57600.0, 9600.0, 2000000.0, \
    "Serial speed; StandardFirmata runs at 57600.") \
  X(int, analog_channel, "analog_channel", "", 1.0, 0.0, 0.0, 15.0, \
    "Analog input of the ball-position rail (0 = A0).") \
  X(int, servo_pin, "servo_pin", "", 1.0, 9.0, 2.0, 127.0, \
    "Digital pin of the beam servo (9 = D9).") \
  X(double, sampling_interval_s, "sampling_interval_ms", "ms", 1e-3, 10.0, 1.0, 1000.0, \
    "Firmata's analog reporting interval (StandardFirmata 2.4 never goes below 10 ms, 2.5 below 1 ms).") \
  X(double, banner_timeout_s, "banner_timeout_s", "s", 1.0, 5.0, 0.0, 60.0, \
    "How long to wait for the board's banner after opening the port (it resets on open) before querying it.") \
  X(double, reply_timeout_s, "reply_timeout_s", "s", 1.0, 1.0, 0.05, 60.0, \
    "How long to wait for each handshake reply.") \
  X(int, sample_timeout_periods, "sample_timeout_periods", "", 1.0, 3.0, 1.0, 10000.0, \
    "Fault when no analog report came for this many loop periods (at least 3 sampling intervals).") \
  X(double, stuck_s, "stuck_s", "s", 1.0, 5.0, 0.0, 3600.0, \
    "Fault when the reading stays exactly the same this long while the beam was tilted both ways; 0 = off.") \
  X(double, stuck_tilt_rad, "stuck_tilt_deg", "deg", 0.017453292519943295, 2.0, 0.1, 45.0, \
    "The tilt each way that must have moved the ball for the stuck-sensor check.") \
  X(double, range_margin_m, "range_margin_cm", "cm", 0.01, 2.0, 0.0, 100.0, \
    "Fault when the calibrated position leaves the beam by more than this.") \
  X(double, reconnect_min_s, "reconnect_min_s", "s", 1.0, 0.5, 0.01, 3600.0, \
    "First wait before reopening the port after a failure; doubles each failure.") \
  X(double, reconnect_max_s, "reconnect_max_s", "s", 1.0, 10.0, 0.01, 3600.0, \
    "Longest wait between reconnection attempts.")
// clang-format on

struct RigParams {
  QBEAM_RIG_PARAMS(QBEAM_PARAM_MEMBER)
};

/// The rig.* keys.
const ParamTable<RigParams>& rig_params();

/// What the handshake learned about the board.
struct BoardInfo {
  int protocol_major = 0;
  int protocol_minor = 0;
  std::string firmware;  ///< e.g. "StandardFirmata.ino"
  int firmware_major = 0;
  int firmware_minor = 0;
  bool banner = false;  ///< it announced itself (reset on open) rather than being queried
  int analog_pin = -1;  ///< the digital pin number of the analog channel (A0 = 14 on an Uno)
  double sampling_interval_s = 0.0;  ///< what the firmware will actually use
};

/// Reads and decodes what `port` brings until `done(message)` returns true (then true),
/// `timeout_s` passes or `stop` is set (false). Not real-time. Throws SerialError when the port
/// fails.
bool read_messages(SerialPort& port, firmata::Decoder& decoder, double timeout_s,
                   const std::atomic<bool>& stop,
                   const std::function<bool(const firmata::Message&)>& done);

/// The handshake over an open port: banner or query, capability and analog-mapping queries (each
/// reply awaited: the Uno's 64-byte receive buffer has no flow control), servo and reporting set
/// up, the beam levelled, the first report awaited. Not real-time; gives up early when `stop`
/// becomes true. Throws SerialError naming the step that failed.
BoardInfo firmata_handshake(SerialPort& port, const RigParams& params,
                            const Calibration& calibration, const std::atomic<bool>& stop);

/// What the loop's side of the link counted, published every period.
struct RigCounters {
  std::uint64_t samples = 0;  ///< analog reports of the rail's channel
  std::uint64_t bytes_read = 0;
  std::uint64_t servo_writes = 0;
  std::uint64_t serial_errors = 0;  ///< read/write failures and hang-ups
  std::uint64_t decode_errors = 0;  ///< partial messages, stray bytes, oversized sysex
  std::uint64_t write_retries = 0;  ///< servo writes that found the output full
  std::int64_t last_sample_ns = 0;  ///< CLOCK_MONOTONIC of the read that brought the newest
  double adc = -1.0;                ///< newest reading; -1 before the first
  double position_m = 0.0;
  double servo_deg = 0.0;  ///< last written
  Fault fault = Fault::kNone;
};

class FirmataPlant final : public Plant {
 public:
  FirmataPlant(std::string path, const RigParams& params, const ExperimentConfig& config,
               const Calibration& calibration);
  ~FirmataPlant() override;
  FirmataPlant(const FirmataPlant&) = delete;
  FirmataPlant& operator=(const FirmataPlant&) = delete;
  FirmataPlant(FirmataPlant&&) = delete;
  FirmataPlant& operator=(FirmataPlant&&) = delete;

  /// Starts the link thread: open, handshake, and reconnect with backoff after every failure.
  void start();

  // --- the loop ---
  Measurement read() override;
  void write(double angle_rad) override;
  [[nodiscard]] bool delivered() const override { return delivered_; }
  [[nodiscard]] Fault fault() const override { return fault_; }
  [[nodiscard]] bool ready() const override;
  bool reset_fault() override;
  [[nodiscard]] std::string_view name() const override { return "firmata"; }

  // --- any thread ---
  [[nodiscard]] nlohmann::json describe() const override;
  void set_calibration(const Calibration& calibration) override;
  /// Not from the loop's thread: it may wait for a write in progress to end.
  [[nodiscard]] RigCounters counters() const { return counters_.read(); }
  /// Completed handshakes since start.
  [[nodiscard]] std::uint64_t connects() const { return connects_.load(std::memory_order_relaxed); }
  [[nodiscard]] bool link_up() const { return link_.load(std::memory_order_acquire) == kUp; }
  /// After the loop has stopped: waits up to `timeout_s` until what was written to the port has
  /// left it (the last servo command with it); false when it did not, or the link is down.
  bool drain_output(double timeout_s);

 private:
  enum LinkState : std::uint8_t { kConnecting, kUp, kDown };

  void link_main();
  void fail(Fault fault, bool link_lost);
  void drain(std::int64_t now_ns);
  void check_sample(std::int64_t now_ns);

  const std::string path_;
  const RigParams params_;
  const double period_s_;
  const double beam_length_m_;

  // Link thread ↔ loop.
  std::atomic<std::uint8_t> link_{kConnecting};
  std::atomic<std::uint64_t> generation_{0};        ///< +1 per handshake
  std::atomic<std::int64_t> sample_timeout_ns_{0};  ///< set before each kUp
  std::unique_ptr<SerialPort> port_;                ///< the loop uses it only while link_ == kUp
  std::atomic<std::uint64_t> connects_{0};
  std::atomic<bool> stop_{false};
  std::thread link_thread_;
  std::condition_variable wake_;

  // Any thread (never the loop).
  mutable std::mutex mutex_;
  std::mutex calibration_writers_;
  BoardInfo board_;
  std::string backend_;
  std::string fallback_reason_;
  std::string last_error_;
  std::uint64_t failed_attempts_ = 0;

  // Calibration: written under calibration_writers_, read by the loop when the version moves.
  rt::Seqlock<Calibration> calibration_in_;
  Calibration calibration_for_link_;  ///< under mutex_

  // The loop's own.
  firmata::Decoder decoder_;
  Calibration calibration_;
  std::uint64_t calibration_version_ = 0;
  std::uint64_t seen_generation_ = 0;
  std::int64_t start_ns_ = 0;
  std::int64_t last_sample_ns_ = 0;
  std::int64_t stuck_since_ns_ = 0;
  double stuck_adc_ = -1.0;
  double stuck_min_rad_ = 0.0;
  double stuck_max_rad_ = 0.0;
  double commanded_rad_ = 0.0;
  bool fresh_ = false;      ///< this period brought a sample
  bool delivered_ = false;  ///< the newest write() went out whole (or the servo held it already)
  int last_written_ = -1;
  Fault fault_ = Fault::kNone;
  RigCounters local_;
  rt::Seqlock<RigCounters> counters_;
};

}  // namespace qbeam::daemon
