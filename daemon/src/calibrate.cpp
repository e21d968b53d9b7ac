// `qbeamd ports` and `qbeamd calibrate`: finding the rig and calibrating it, before serving.
#include "calibrate.hpp"

#include <cmath>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.hpp"
#include "experiment_report.hpp"
#include "rig/firmata_plant.hpp"
#include "serve.hpp"
#include "text_format.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;
constexpr double kCmPerM = 100.0;
constexpr double kSampleSeconds = 0.5;
constexpr double kTestTiltDeg = 10.0;

std::string hex4(int value) {
  std::ostringstream out;
  out << std::hex << std::setw(4) << std::setfill('0') << value;
  return out.str();
}

/// The mean reading of `channel` over `seconds`. Throws SerialError when none arrives.
double average_adc(SerialPort& port, int channel, double seconds) {
  firmata::Decoder decoder;
  double sum = 0.0;
  int count = 0;
  const std::atomic<bool> never{false};
  read_messages(port, decoder, seconds, never, [&](const firmata::Message& m) {
    if (m.kind == firmata::Message::Kind::kAnalog && m.channel == channel) {
      sum += m.value;
      ++count;
    }
    return false;  // the whole time
  });
  if (count == 0) {
    throw SerialError(port.path() + ": no analog reports from A" + std::to_string(channel));
  }
  return sum / count;
}

void move_servo(SerialPort& port, const RigParams& rig, const Calibration& c, double servo_deg) {
  const firmata::Packet p = firmata::analog_write(rig.servo_pin, c.servo_wire_value(servo_deg));
  if (!port.write_all(p.view(), 1.0)) {
    throw SerialError(port.path() + ": cannot move the servo");
  }
}

/// One line from the person; throws UsageError at end of input.
std::string ask(std::istream& in, std::ostream& out, const std::string& prompt) {
  out << prompt << std::flush;
  std::string line;
  if (!std::getline(in, line)) {
    throw UsageError{"calibrate: input ended before the calibration was complete; nothing saved"};
  }
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) {
    line.pop_back();
  }
  return line;
}

}  // namespace

int run_ports_command(bool as_json, std::ostream& out) {
  const std::vector<PortInfo> ports = list_serial_ports();
  if (as_json) {
    json list = json::array();
    for (const auto& p : ports) {
      list.push_back({{"name", p.name},
                      {"description", p.description},
                      {"transport", p.transport},
                      {"usb_vid", p.usb_vid >= 0 ? json(hex4(p.usb_vid)) : json(nullptr)},
                      {"usb_pid", p.usb_pid >= 0 ? json(hex4(p.usb_pid)) : json(nullptr)},
                      {"manufacturer", p.manufacturer},
                      {"product", p.product},
                      {"serial_number", p.serial_number},
                      {"arduino", p.arduino}});
    }
    out << json{{"ports", list}}.dump(2) << "\n";
    return 0;
  }
  if (ports.empty()) {
    out << "no serial ports found (is the board plugged in? see docs/HARDWARE.md)\n";
    return 0;
  }
  for (const auto& p : ports) {
    out << p.name << "  " << p.transport;
    if (p.usb_vid >= 0) {
      out << " " << hex4(p.usb_vid) << ":" << hex4(p.usb_pid);
    }
    if (!p.product.empty() || !p.description.empty()) {
      out << "  " << (p.product.empty() ? p.description : p.product);
    }
    if (p.arduino) {
      out << "  [Arduino]";
    }
    out << "\n";
  }
  return 0;
}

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
  ask(in, out, "1/4  Roll the ball to the end that is 0 cm and hold it there; press Enter. ");
  const double adc_near = average_adc(*port, config.rig.analog_channel, kSampleSeconds);
  out << "     reads " << fixed(adc_near, 1) << "\n";
  ask(in, out, "2/4  Now hold it at the other end (" + far_cm + " cm); press Enter. ");
  const double adc_far = average_adc(*port, config.rig.analog_channel, kSampleSeconds);
  out << "     reads " << fixed(adc_far, 1) << "\n";
  if (std::abs(adc_far - adc_near) < 20.0) {
    throw UsageError{"calibrate: the two ends read " + fixed(adc_near, 1) + " and " +
                     fixed(adc_far, 1) + ": is the rail's wiper on A" +
                     std::to_string(config.rig.analog_channel) +
                     " and the rail between 5 V and ground? Nothing saved"};
  }
  c.point_count = 2;
  c.points[0] = adc_near < adc_far ? AdcPoint{adc_near, 0.0} : AdcPoint{adc_far, length_m};
  c.points[1] = adc_near < adc_far ? AdcPoint{adc_far, length_m} : AdcPoint{adc_near, 0.0};

  double level = c.servo_level_deg;
  move_servo(*port, config.rig, c, level);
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
    move_servo(*port, config.rig, c, level);
  }
  c.servo_level_deg = level;

  move_servo(*port, config.rig, c, std::min(180.0, level + kTestTiltDeg));
  std::string answer;
  do {
    answer = ask(in, out,
                 "4/4  The servo turned " + fixed(kTestTiltDeg, 0) + " degrees further. Is the " +
                     far_cm + " cm end lower now? [y/n] ");
  } while (answer != "y" && answer != "n");
  c.sign = answer == "y" ? 1 : -1;
  const std::string ratio = ask(
      in, out, "     How many degrees did the beam tilt? (Enter: as many as the servo, ratio 1) ");
  if (!ratio.empty()) {
    double beam_deg = 0.0;
    try {
      beam_deg = std::stod(ratio);
    } catch (const std::exception&) {
      beam_deg = 0.0;
    }
    if (!(beam_deg > 0.0)) {
      throw UsageError{"calibrate: '" + ratio + "' is not a positive angle; nothing saved"};
    }
    c.servo_deg_per_beam_deg = kTestTiltDeg / beam_deg;
  } else {
    c.servo_deg_per_beam_deg = 1.0;
  }
  move_servo(*port, config.rig, c, level);

  if (auto error = validate(c, length_m, limit_rad)) {
    throw UsageError{"calibrate: " + *error + "; nothing saved"};
  }
  std::filesystem::create_directories(file.parent_path());
  write_file_atomically(file, calibration_to_json(c).dump(2) + "\n");
  out << "\nsaved " << file.string() << ":\n" << calibration_to_json(c).dump(2) << "\n";
  return 0;
}

}  // namespace qbeam::daemon
