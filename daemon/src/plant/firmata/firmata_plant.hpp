#pragma once
/// @file The rig: an Arduino Uno with stock StandardFirmata over a serial port. Opening it, the
/// handshake and reconnects run on a link thread of their own, which is also the port's reader
/// while the link is up: a read(2) of a tty with nothing in it waits for the kernel's worker that
/// moves received bytes to the line discipline (tty_buffer_flush_work, at normal priority), and
/// the loop must never wait for that. The link thread hands the bytes over a lock-free ring; the
/// loop decodes them and writes the servo's commands (write(2) does not wait). The class is the
/// boundary between the two: its loop side is in firmata_plant.cpp, its link side in
/// firmata_link.cpp.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "plant/firmata/calibration.hpp"
#include "plant/firmata/firmata.hpp"
#include "plant/firmata/handshake.hpp"
#include "plant/firmata/rig_params.hpp"
#include "plant/firmata/serial_port.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/experiment_config.hpp"
#include "qbeam/core/thread_safety.hpp"
#include "rt/seqlock.hpp"
#include "rt/spsc_ring.hpp"
#include "rt/thread.hpp"

namespace qbeam::daemon {

/// What the loop's side of the link counted, published every period.
struct RigCounters {
  std::uint64_t samples = 0;  ///< analog reports of the rail's channel
  std::uint64_t bytes_read = 0;
  std::uint64_t servo_writes = 0;
  std::uint64_t serial_errors = 0;  ///< read/write failures and hang-ups
  std::uint64_t decode_errors = 0;  ///< partial messages, stray bytes, oversized sysex, readings
                                    ///< above the converter's range
  std::uint64_t write_retries = 0;  ///< servo writes that found the output full
  std::uint64_t dropouts = 0;       ///< readings taken for a wiper off the track, not used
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
  /// With `fifo_priority` (1..99) it runs SCHED_FIFO at that priority where the process may
  /// (pass one below the loop's: the bytes it reads are the loop's samples, and how soon it is
  /// scheduled after they arrive is how old they are); otherwise, and without the privilege
  /// (logged), SCHED_OTHER. Its stack is prefaulted, as the loop's is (rt::FifoThread).
  void start(int fifo_priority = 0);
  /// Stops the link thread and closes the port (the advisory lock goes with it), so that another
  /// process may open the board: after the loop has stopped, for a commissioning. The plant
  /// stays down from then on.
  void release();

  // --- the loop ---
  Measurement read() QBEAM_REQUIRES(rt::loop_thread) override;
  void write(double angle_rad) QBEAM_REQUIRES(rt::loop_thread) override;
  [[nodiscard]] bool delivered() const QBEAM_REQUIRES(rt::loop_thread) override {
    return delivered_;
  }
  [[nodiscard]] Fault fault() const QBEAM_REQUIRES(rt::loop_thread) override { return fault_; }
  [[nodiscard]] bool ready() const QBEAM_REQUIRES(rt::loop_thread) override;
  bool reset_fault() QBEAM_REQUIRES(rt::loop_thread) override;
  [[nodiscard]] PlantKind kind() const override { return PlantKind::kFirmata; }

  // --- any thread ---
  [[nodiscard]] nlohmann::json describe() const QBEAM_EXCLUDES(rt::loop_thread) override;
  [[nodiscard]] PlantHealth health() const QBEAM_EXCLUDES(rt::loop_thread) override;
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
  enum Link : std::uint8_t { kConnecting, kUp, kDown };
  static LinkState link_state(std::uint8_t link);

  void link_main();
  void receive(MutexLock& lock) QBEAM_REQUIRES(mutex_);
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
  std::atomic<int> analog_max_{16383};              ///< set before each kUp
  std::unique_ptr<SerialPort> port_;                ///< the loop writes it only while link_ == kUp
  /// Received bytes, link thread → loop; emptied by the link thread while the link is not up
  /// (the loop pops only while it is). 16 KiB: nearly 3 s of 57600 baud.
  rt::SpscRing<std::uint8_t, 16384> rx_;
  enum RxEnd : std::uint8_t { kRxOpen, kRxHangup, kRxError };
  /// How the reads ended, set after the last byte was pushed: the loop faults once it has
  /// decoded what came before.
  std::atomic<std::uint8_t> rx_end_{kRxOpen};
  std::atomic<std::uint64_t> connects_{0};
  std::atomic<bool> stop_{false};
  std::optional<rt::FifoThread> link_thread_;
  std::condition_variable wake_;

  // Any thread (never the loop).
  mutable Mutex mutex_;
  Mutex calibration_writers_;
  BoardInfo board_ QBEAM_GUARDED_BY(mutex_);
  std::string backend_ QBEAM_GUARDED_BY(mutex_);
  std::string fallback_reason_ QBEAM_GUARDED_BY(mutex_);
  std::string last_error_ QBEAM_GUARDED_BY(mutex_);
  std::uint64_t failed_attempts_ QBEAM_GUARDED_BY(mutex_) = 0;

  // Calibration: written under calibration_writers_, read by the loop when the version moves.
  rt::Seqlock<Calibration> calibration_in_;
  Calibration calibration_for_link_ QBEAM_GUARDED_BY(mutex_);  ///< under mutex_

  // The loop's own.
  firmata::Decoder decoder_;
  Calibration calibration_;
  std::uint64_t calibration_version_ = 0;
  std::uint64_t seen_generation_ = 0;
  std::int64_t start_ns_ = 0;
  std::int64_t last_sample_ns_ = 0;
  std::int64_t stuck_since_ns_ = 0;
  double stuck_adc_ = -1.0;
  std::int64_t taken_ns_ = 0;  ///< when the last reading was taken (not a dropout); 0: none yet
  double stuck_min_rad_ = 0.0;
  double stuck_max_rad_ = 0.0;
  double commanded_rad_ = 0.0;
  std::uint64_t impossible_readings_ = 0;  ///< reports above the converter's range
  bool fresh_ = false;                     ///< this period brought a sample
  bool delivered_ = false;  ///< the newest write() went out whole (or the servo held it already)
  int last_written_ = -1;
  Fault fault_ = Fault::kNone;
  RigCounters local_;
  rt::Seqlock<RigCounters> counters_;
};

}  // namespace qbeam::daemon
