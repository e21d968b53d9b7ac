// `qbeamd ports`: the serial ports, with USB ids and product, Arduinos marked.
#include "commands/ports.hpp"

#include <iomanip>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>

#include "plant/firmata/serial_port.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;

std::string hex4(int value) {
  std::ostringstream out;
  out << std::hex << std::setw(4) << std::setfill('0') << value;
  return out.str();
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

}  // namespace qbeam::daemon
