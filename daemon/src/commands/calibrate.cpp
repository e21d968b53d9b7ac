// `qbeamd calibrate`: a person walks the rig through its calibration before serving.
#include "commands/calibrate.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <thread>

#include "commands/experiment.hpp"
#include "commands/experiment_report.hpp"
#include "common/atomic_file.hpp"
#include "common/text_format.hpp"
#include "config/serve_config.hpp"
#include "plant/firmata/firmata_plant.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;
constexpr double kSampleSeconds = 0.5;
constexpr double kTestTiltDeg = 10.0;
/// Readings of a held ball spread less than this (0.6 cm of a 40 cm rail); more: it moved.
constexpr double kSteadyCounts = 16.0;

/// Fresh readings of one channel: their mean and spread.
struct Sampled {
  double mean = 0.0;
  double min = 0.0;
  double max = 0.0;
  int count = 0;
};

/// Reads `channel` for `seconds` from now on: whatever the port buffered before (reports from
/// while the person was still moving the ball) is discarded first. Throws SerialError when none
/// arrives.
Sampled sample_fresh(SerialPort& port, int channel, double seconds) {
  port.discard_input();
  firmata::Decoder decoder;  // a message cut by the discard is dropped by a new decoder
  Sampled out;
  double sum = 0.0;
  const std::atomic<bool> never{false};
  read_messages(port, decoder, seconds, never, [&](const firmata::Message& m) {
    if (m.kind == firmata::Message::Kind::kAnalog && m.channel == channel) {
      const auto value = static_cast<double>(m.value);
      out.min = out.count == 0 ? value : std::min(out.min, value);
      out.max = out.count == 0 ? value : std::max(out.max, value);
      sum += value;
      ++out.count;
    }
    return false;  // the whole time
  });
  if (out.count == 0) {
    throw SerialError(port.path() + ": no analog reports from A" + std::to_string(channel));
  }
  out.mean = sum / out.count;
  return out;
}

/// While the person holds the ball and before they press Enter: the live reading, on its own
/// thread, four times a second. The thread alone uses the port and `out` until stop().
class LiveReading {
 public:
  LiveReading(SerialPort& port, int channel, const Calibration& c, std::ostream& out)
      : thread_([this, &port, channel, c, &out] { run(port, channel, c, out); }) {}
  LiveReading(const LiveReading&) = delete;
  LiveReading& operator=(const LiveReading&) = delete;
  LiveReading(LiveReading&&) = delete;
  LiveReading& operator=(LiveReading&&) = delete;
  ~LiveReading() { stop(); }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) {
      thread_.join();
    }
  }

 private:
  void run(SerialPort& port, int channel, const Calibration& c, std::ostream& out) {
    firmata::Decoder decoder;
    while (!stop_.load()) {
      double newest = -1.0;
      try {
        read_messages(port, decoder, kLiveInterval_s, stop_, [&](const firmata::Message& m) {
          if (m.kind == firmata::Message::Kind::kAnalog && m.channel == channel) {
            newest = m.value;
          }
          return false;
        });
      } catch (const SerialError&) {
        return;  // the sampling that follows reports it
      }
      if (newest >= 0.0 && !stop_.load()) {
        out << "\r     live: " << fixed(newest, 0) << " ("
            << fixed(c.position_m(newest) * kCmPerM, 1) << " cm)  " << std::flush;
      }
    }
  }
  static constexpr double kLiveInterval_s = 0.25;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

void move_servo(SerialPort& port, const RigParams& rig, const Calibration& c, double servo_deg) {
  const firmata::Packet p = firmata::analog_write(rig.servo_pin, c.servo_wire_value(servo_deg));
  if (!port.write_all(p.view(), 1.0)) {
    throw SerialError(port.path() + ": cannot move the servo");
  }
}

/// One line from the person; throws UsageError at end of input. Touches `in` only.
std::string read_answer(std::istream& in) {
  std::string line;
  if (!std::getline(in, line)) {
    throw UsageError{"calibrate: input ended before the calibration was complete; nothing saved"};
  }
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) {
    line.pop_back();
  }
  return line;
}

/// The prompt, then one line from the person.
std::string ask(std::istream& in, std::ostream& out, const std::string& prompt) {
  out << prompt << std::flush;
  return read_answer(in);
}

/// One end of the rail: the live reading while the person holds the ball there, then the mean of
/// fresh, steady readings once they press Enter; asked again while the ball moves.
double measure_end(SerialPort& port, int channel, const Calibration& c, std::istream& in,
                   std::ostream& out, const std::string& prompt) {
  while (true) {
    {
      out << prompt << "\n" << std::flush;
      LiveReading live(port, channel, c, out);  // the only writer of `out` until it stops
      (void)read_answer(in);
      live.stop();
    }
    const Sampled s = sample_fresh(port, channel, kSampleSeconds);
    out << "\n";
    if (s.max - s.min >= kSteadyCounts) {
      out << "     the reading moved from " << fixed(s.min, 0) << " to " << fixed(s.max, 0)
          << " while it was sampled (" << s.count
          << " readings): hold the ball still against the end, then press Enter again\n";
      continue;
    }
    out << "     reads " << fixed(s.mean, 1) << " (" << s.count << " readings, spread "
        << fixed(s.max - s.min, 0) << ")\n";
    return s.mean;
  }
}

/// Servo degrees either side of level that roll the ball onto an end stop when the rig finds its
/// ends itself: through a 4.5:1 linkage still 4.4 degrees of beam, 54 cm/s^2 of the ball's
/// acceleration, over a sticky rail's breakaway friction.
constexpr double kEndTiltDeg = 20.0;
/// How long the ball may take to reach an end stop and come to rest there.
constexpr double kEndTimeout_s = 15.0;

/// The beam tilted by `servo_deg` and held until the ball rests at the end it rolled to: two
/// steady half-seconds in a row that agree. Its reading; UsageError when it does not come to rest.
double reading_at_rest(SerialPort& port, const RigParams& rig, const Calibration& c,
                       double servo_deg, std::ostream& out) {
  move_servo(port, rig, c, servo_deg);
  out << "     servo at " << fixed(servo_deg, 1) << " deg: " << std::flush;
  // The servo's travel and a sticky ball's breakaway: a ball that has not started yet must not
  // pass for one at rest.
  std::this_thread::sleep_for(std::chrono::duration<double>(kSampleSeconds));
  std::optional<Sampled> before;
  for (double waited_s = 0.0; waited_s < kEndTimeout_s; waited_s += kSampleSeconds) {
    const Sampled s = sample_fresh(port, rig.analog_channel, kSampleSeconds);
    const bool steady = s.max - s.min < kSteadyCounts;
    if (steady && before && std::abs(s.mean - before->mean) < kSteadyCounts) {
      out << "the ball rests at " << fixed(s.mean, 1) << " after "
          << fixed(waited_s + 2.0 * kSampleSeconds, 1) << " s\n";
      return s.mean;
    }
    before = steady ? std::optional<Sampled>(s) : std::nullopt;
  }
  move_servo(port, rig, c, c.servo_level_deg);
  throw UsageError{"calibrate: the ball did not come to rest at an end within " +
                   fixed(kEndTimeout_s, 0) + " s of tilting the servo to " + fixed(servo_deg, 1) +
                   " degrees (is the ball on the beam, and does the servo move it?); the beam is "
                   "level, nothing saved"};
}

/// Steps 1, 2 and the servo's direction by the rig itself: the ball rolled onto each end stop.
/// The end with the lower reading is 0 cm (the goal state is the middle, so either way round
/// serves); the sign is the direction that lowered the far end.
void ends_by_tilt(SerialPort& port, const RigParams& rig, Calibration& c, double length_m,
                  std::ostream& out) {
  out << "1-2/4  The rig finds its ends: the beam tilts the ball onto each end stop in turn.\n";
  const double up = std::min(180.0, c.servo_level_deg + kEndTiltDeg);
  const double down = std::max(0.0, c.servo_level_deg - kEndTiltDeg);
  const double adc_up = reading_at_rest(port, rig, c, up, out);
  const double adc_down = reading_at_rest(port, rig, c, down, out);
  move_servo(port, rig, c, c.servo_level_deg);
  if (std::abs(adc_up - adc_down) < 20.0) {
    throw UsageError{"calibrate: the ends read " + fixed(adc_up, 1) + " and " + fixed(adc_down, 1) +
                     " with the beam tilted either way: is the rail's wiper "
                     "on A" +
                     std::to_string(rig.analog_channel) +
                     ", and does the servo tilt the beam? Nothing saved"};
  }
  c.point_count = 2;
  c.points[0] = AdcPoint{std::min(adc_up, adc_down), 0.0};
  c.points[1] = AdcPoint{std::max(adc_up, adc_down), length_m};
  // A larger servo angle sent the ball to the far end: it lowered that end.
  c.sign = adc_up > adc_down ? 1 : -1;
  out << "     0 cm reads " << fixed(c.points[0].adc, 1) << ", " << fixed(length_m * kCmPerM, 0)
      << " cm reads " << fixed(c.points[1].adc, 1) << "; a larger servo angle lowers the "
      << (c.sign > 0 ? "far" : "near") << " end (sign " << c.sign << ")\n";
}

/// The linkage ratio from the beam's tilt for the servo's kTestTiltDeg, asked until it is one the
/// rig can use. When the servo cannot reach the configured angle limit from its level, offers the
/// tilt it can reach as this rig's limit (servo.beam_limit_deg).
void ask_linkage(Calibration& c, double limit_deg, std::istream& in, std::ostream& out) {
  while (true) {
    const std::string answer =
        ask(in, out,
            "     How many degrees did the beam tilt? (Enter: as many as the servo, ratio 1) ");
    double beam_deg = kTestTiltDeg;
    if (!answer.empty()) {
      try {
        std::size_t used = 0;
        beam_deg = std::stod(answer, &used);
        if (used != answer.size()) {
          beam_deg = 0.0;
        }
      } catch (const std::exception&) {
        beam_deg = 0.0;
      }
    }
    if (!(beam_deg > 0.0)) {
      out << "     '" << answer << "' is not a positive angle in degrees\n";
      continue;
    }
    const double ratio = kTestTiltDeg / beam_deg;
    if (ratio < 0.1 || ratio > 10.0) {
      out << "     " << fixed(beam_deg, 2) << " degrees of tilt for " << fixed(kTestTiltDeg, 0)
          << " of servo is a linkage ratio of " << fixed(ratio, 2)
          << "; one from 0.1 to 10 is expected (a tilt from " << fixed(kTestTiltDeg / 10.0, 1)
          << " to " << fixed(kTestTiltDeg / 0.1, 0) << " degrees)\n";
      continue;
    }
    c.servo_deg_per_beam_deg = ratio;
    c.beam_limit_deg = 0.0;
    const double reach_deg = reachable_beam_deg(c);
    if (reach_deg >= limit_deg) {
      return;
    }
    // Tenths of a degree, rounded down: the limit must stay within reach.
    const double offered = std::floor(reach_deg * 10.0) / 10.0;
    out << "     with ratio " << fixed(ratio, 2) << " the servo's 0-180 degrees reach only ±"
        << fixed(offered, 1) << " degrees of beam tilt from its level at "
        << fixed(c.servo_level_deg, 1) << " (the angle limit is ±" << fixed(limit_deg, 1) << ").\n";
    std::string use;
    do {
      use = ask(in, out,
                "     Use ±" + fixed(offered, 1) +
                    " degrees as this rig's angle limit? [y: yes / n: answer the tilt again] ");
    } while (use != "y" && use != "n");
    if (use == "y" && offered >= 1.0) {
      c.beam_limit_deg = offered;
      return;
    }
    if (use == "y") {
      out << "     less than 1 degree of tilt cannot balance a ball; check the linkage\n";
    }
  }
}

/// Step 3: the person levels the beam, nudging the servo; its level saved in `c`.
void ask_level(SerialPort& port, const RigParams& rig, Calibration& c, std::istream& in,
               std::ostream& out) {
  double level = c.servo_level_deg;
  move_servo(port, rig, c, level);
  out << "3/4  Level the beam: type a servo angle in degrees, or + / - to nudge it by 1 degree,\n"
         "     then Enter; an empty line when the beam is level.\n";
  while (true) {
    const std::string line = ask(in, out, "     servo " + fixed(level, 1) + " deg> ");
    if (line.empty()) {
      break;
    }
    double next = level;
    if (line.find_first_not_of('+') == std::string::npos) {
      next += static_cast<double>(line.size());
    } else if (line.find_first_not_of('-') == std::string::npos) {
      next -= static_cast<double>(line.size());
    } else {
      try {
        std::size_t used = 0;
        next = std::stod(line, &used);
        if (used != line.size()) {
          throw std::invalid_argument(line);
        }
      } catch (const std::exception&) {
        out << "     not an angle: '" << line << "'\n";
        continue;
      }
    }
    if (!(next >= 0.0 && next <= 180.0)) {
      out << "     the servo goes from 0 to 180 degrees\n";
      continue;
    }
    level = next;
    move_servo(port, rig, c, level);
  }
  c.servo_level_deg = level;
}

/// Checks and saves `c` as `file`, atomically; shows it.
int save_calibration(const Calibration& c, const std::filesystem::path& file, double length_m,
                     double limit_rad, std::ostream& out) {
  if (auto error = validate(c, length_m, limit_rad)) {
    throw UsageError{"calibrate: " + *error + "; nothing saved"};
  }
  std::filesystem::create_directories(file.parent_path());
  write_file_atomically(file, calibration_to_json(c).dump(2) + "\n");
  out << "\nsaved " << file.string() << ":\n" << calibration_to_json(c).dump(2) << "\n";
  return 0;
}

}  // namespace

int run_calibrate_command(const CalibrateOptions& options, std::istream& in, std::ostream& out) {
  ServeOptions serve;
  serve.config_file = options.config_file;
  serve.state_dir = options.state_dir;
  serve.assignments = options.assignments;
  serve.plant = "firmata";
  serve.serial = options.serial;
  serve.http = "off";
  const ServeConfig config = build_serve_config(serve);
  const double length_m = config.experiment.plant.beam_length_m;
  const double limit_rad = config.experiment.plant.angle_limit_rad;
  const std::filesystem::path file = std::filesystem::path(config.state_dir) / "calibration.json";
  Calibration c = default_calibration(length_m);
  try {
    c = load_calibration(file, length_m, limit_rad).value_or(c);
  } catch (const std::exception& e) {
    out << "the saved calibration does not load (" << e.what() << "); starting from defaults\n";
  }

  out << "connecting to " << config.serial << " (the board resets; a few seconds)...\n"
      << std::flush;
  const std::atomic<bool> never{false};
  const auto port = open_serial_port(config.serial, config.rig.baud);
  const BoardInfo board = firmata_handshake(*port, config.rig, c, never);
  out << "connected: " << board.firmware << " " << board.firmware_major << "."
      << board.firmware_minor << " over " << port->backend() << "; sensor A"
      << config.rig.analog_channel << ", servo D" << config.rig.servo_pin << "\n\n";

  const std::string far_cm = fixed(length_m * kCmPerM, 0);
  const int channel = config.rig.analog_channel;
  if (options.by_tilt) {
    ends_by_tilt(*port, config.rig, c, length_m, out);
    if (!options.keep_linkage) {
      ask_level(*port, config.rig, c, in, out);
      move_servo(*port, config.rig, c, std::min(180.0, c.servo_level_deg + kTestTiltDeg));
      out << "4/4  The servo turned " << fixed(kTestTiltDeg, 0) << " degrees further.\n";
      ask_linkage(c, limit_rad / kRadPerDeg, in, out);
    } else {
      out << "3-4/4  Kept: the servo level at " << fixed(c.servo_level_deg, 1)
          << " deg, the linkage " << fixed(c.servo_deg_per_beam_deg, 2)
          << " servo degrees per beam degree (--keep-linkage)\n";
    }
    move_servo(*port, config.rig, c, c.servo_level_deg);
    return save_calibration(c, file, length_m, limit_rad, out);
  }
  const double adc_near =
      measure_end(*port, channel, c, in, out,
                  "1/4  Roll the ball to the end that is 0 cm and hold it there; press Enter.");
  const double adc_far =
      measure_end(*port, channel, c, in, out,
                  "2/4  Now hold it at the other end (" + far_cm + " cm); press Enter.");
  if (std::abs(adc_far - adc_near) < 20.0) {
    throw UsageError{"calibrate: the two ends read " + fixed(adc_near, 1) + " and " +
                     fixed(adc_far, 1) + ": is the rail's wiper on A" + std::to_string(channel) +
                     " and the rail between 5 V and ground? Nothing saved"};
  }
  c.point_count = 2;
  c.points[0] = adc_near < adc_far ? AdcPoint{adc_near, 0.0} : AdcPoint{adc_far, length_m};
  c.points[1] = adc_near < adc_far ? AdcPoint{adc_far, length_m} : AdcPoint{adc_near, 0.0};

  ask_level(*port, config.rig, c, in, out);
  const double level = c.servo_level_deg;

  move_servo(*port, config.rig, c, std::min(180.0, level + kTestTiltDeg));
  std::string answer;
  do {
    answer = ask(in, out,
                 "4/4  The servo turned " + fixed(kTestTiltDeg, 0) + " degrees further. Is the " +
                     far_cm + " cm end lower now? [y/n] ");
  } while (answer != "y" && answer != "n");
  c.sign = answer == "y" ? 1 : -1;
  ask_linkage(c, limit_rad / kRadPerDeg, in, out);
  move_servo(*port, config.rig, c, level);
  return save_calibration(c, file, length_m, limit_rad, out);
}

}  // namespace qbeam::daemon
