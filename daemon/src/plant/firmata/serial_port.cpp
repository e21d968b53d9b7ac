#include "plant/firmata/serial_port.hpp"

#include <fcntl.h>
#include <libserialport.h>
#include <poll.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>

namespace qbeam::daemon {
namespace {

/// Who else has `device` open: "pid 1234 (qbeamd serve --plant firmata …)", or "another program"
/// when /proc does not say (another user's processes without root).
std::string holder_of(const std::filesystem::path& device) {
  namespace fs = std::filesystem;
  const std::string self = std::to_string(::getpid());
  std::error_code ec;
  for (const auto& proc : fs::directory_iterator("/proc", ec)) {
    const std::string pid = proc.path().filename().string();
    if (pid.empty() || pid.find_first_not_of("0123456789") != std::string::npos || pid == self) {
      continue;
    }
    std::error_code fd_ec;
    for (const auto& fd : fs::directory_iterator(proc.path() / "fd", fd_ec)) {
      std::error_code link_ec;
      if (fs::read_symlink(fd.path(), link_ec) != device) {
        continue;
      }
      std::ifstream in(proc.path() / "cmdline");
      std::string command((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      while (!command.empty() && command.back() == '\0') {
        command.pop_back();
      }
      std::replace(command.begin(), command.end(), '\0', ' ');
      constexpr std::size_t kMost = 80;
      if (command.size() > kMost) {
        command = command.substr(0, kMost) + "…";
      }
      return "pid " + pid + (command.empty() ? "" : " (" + command + ")");
    }
  }
  return "another program";
}

/// Opens `device` only to hold an advisory lock on it; throws SerialError naming the holder when
/// another open file has it. Opening does not configure the port or touch its buffers.
int lock_device(const std::filesystem::path& device) {
  const int fd = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int error = errno;
    throw SerialError(device.string() + ": " + std::strerror(error) +
                      (error == EBUSY ? " (in use by " + holder_of(device) + ")" : ""));
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    ::close(fd);
    if (error == EWOULDBLOCK) {
      throw SerialError(device.string() + ": in use by " + holder_of(device) +
                        "; one program at a time drives the rig (stop it first)");
    }
    throw SerialError(device.string() + ": cannot lock (" + std::strerror(error) + ")");
  }
  return fd;
}

std::string errno_text(int error) { return std::strerror(error); }

speed_t termios_speed(int baud) {
  switch (baud) {
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 500000:
      return B500000;
    case 921600:
      return B921600;
    case 1000000:
      return B1000000;
    case 2000000:
      return B2000000;
    default:
      throw SerialError("baud rate " + std::to_string(baud) +
                        " is not one termios offers (9600, 19200, 38400, 57600, 115200, ...)");
  }
}

/// Raw 8N1 at `baud`, no flow control, HUPCL cleared, non-blocking, exclusive.
void configure_descriptor(int fd, const std::string& path, int baud, bool set_line) {
  termios tio{};
  if (tcgetattr(fd, &tio) != 0) {
    throw SerialError(path + ": not a terminal (" + errno_text(errno) + ")");
  }
  if (set_line) {
    cfmakeraw(&tio);
    const speed_t speed = termios_speed(baud);
    cfsetispeed(&tio, speed);
    cfsetospeed(&tio, speed);
    tio.c_cflag &= ~static_cast<tcflag_t>(CSIZE | PARENB | CSTOPB | CRTSCTS);
    tio.c_cflag |= CS8 | CLOCAL | CREAD;
    tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  }
  // VMIN 1: with O_NONBLOCK an empty read is EAGAIN and 0 means hang-up. (VMIN 0 and VTIME 0,
  // libserialport's choice, make an empty read return 0 as well.)
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  tio.c_cflag &= ~static_cast<tcflag_t>(HUPCL);  // closing must not drop DTR (it resets the Uno)
  if (tcsetattr(fd, TCSANOW, &tio) != 0) {
    throw SerialError(path + ": cannot configure (" + errno_text(errno) + ")");
  }
  const int flags = fcntl(fd, F_GETFL);
  if (flags < 0 || fcntl(fd, F_SETFL, flags | O_NONBLOCK) != 0) {
    throw SerialError(path + ": cannot make non-blocking (" + errno_text(errno) + ")");
  }
  if (ioctl(fd, TIOCEXCL) != 0) {
    throw SerialError(path + ": cannot take exclusive access (" + errno_text(errno) + ")");
  }
}

class TermiosPort final : public SerialPort {
 public:
  TermiosPort(const std::string& path, int baud, std::string fallback_reason) {
    path_ = path;
    fallback_reason_ = std::move(fallback_reason);
    fd_ = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) {
      const int error = errno;
      throw SerialError(path + ": " + errno_text(error) +
                        (error == EBUSY ? " (another program has it open: qbeamd serve?)" : ""));
    }
    try {
      configure_descriptor(fd_, path, baud, true);
    } catch (...) {
      ::close(fd_);
      throw;
    }
    tcflush(fd_, TCIOFLUSH);
  }
  ~TermiosPort() override { ::close(fd_); }
  [[nodiscard]] std::string_view backend() const override { return "termios"; }
};

class LibSerialPort final : public SerialPort {
 public:
  /// Takes an opened, configured sp_port.
  LibSerialPort(sp_port* port, const std::string& path, int baud) : port_(port) {
    path_ = path;
    if (sp_get_port_handle(port_, &fd_) != SP_OK) {
      close_port();
      throw SerialError(path + ": libserialport gave no descriptor");
    }
    try {
      configure_descriptor(fd_, path, baud, false);
    } catch (...) {
      close_port();
      throw;
    }
    sp_flush(port_, SP_BUF_BOTH);
  }
  ~LibSerialPort() override { close_port(); }
  [[nodiscard]] std::string_view backend() const override { return "libserialport"; }

 private:
  void close_port() {
    sp_close(port_);
    sp_free_port(port_);
  }
  sp_port* port_;
};

std::string sp_error_text() {
  char* text = sp_last_error_message();
  std::string out = text != nullptr ? text : "unknown error";
  sp_free_error_message(text);
  while (!out.empty() && (out.back() == '\n' || out.back() == '.')) {
    out.pop_back();
  }
  return out;
}

/// The port through libserialport, or nothing with the reason it refused.
std::unique_ptr<SerialPort> try_libserialport(const std::string& path, int baud,
                                              std::string& refused) {
  sp_port* port = nullptr;
  if (sp_get_port_by_name(path.c_str(), &port) != SP_OK) {
    refused = "libserialport does not know " + path + " (" + sp_error_text() + ")";
    return nullptr;
  }
  if (sp_open(port, SP_MODE_READ_WRITE) != SP_OK) {
    refused = "libserialport cannot open it (" + sp_error_text() + ")";
    sp_free_port(port);
    return nullptr;
  }
  if (sp_set_baudrate(port, baud) != SP_OK || sp_set_bits(port, 8) != SP_OK ||
      sp_set_parity(port, SP_PARITY_NONE) != SP_OK || sp_set_stopbits(port, 1) != SP_OK ||
      sp_set_flowcontrol(port, SP_FLOWCONTROL_NONE) != SP_OK) {
    const std::string reason = sp_error_text();
    sp_close(port);
    sp_free_port(port);
    throw SerialError(path + ": cannot configure " + std::to_string(baud) + " 8N1 (" + reason +
                      ")");
  }
  return std::make_unique<LibSerialPort>(port, path, baud);
}

double monotonic_s() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

std::string text_or_empty(const char* text) { return text != nullptr ? text : ""; }

}  // namespace

SerialPort::~SerialPort() {
  if (lock_fd_ >= 0) {
    ::close(lock_fd_);  // after the derived class closed the port itself
  }
}

void SerialPort::discard_input() {
  tcflush(fd_, TCIFLUSH);
  std::array<std::uint8_t, 256> scratch{};
  while (read_some(scratch).status == IoStatus::kOk) {
  }
}

bool SerialPort::drain(double timeout_s) const {
  const double deadline = monotonic_s() + timeout_s;
  for (;;) {
    int queued = 0;
    if (ioctl(fd_, TIOCOUTQ, &queued) != 0) {
      return false;
    }
    if (queued == 0) {
      return true;
    }
    if (monotonic_s() >= deadline) {
      return false;
    }
    timespec pause{0, 1'000'000};
    nanosleep(&pause, nullptr);
  }
}

// NOLINTNEXTLINE(readability-make-member-function-const): moves bytes off the port
IoResult SerialPort::read_some(std::span<std::uint8_t> buffer) {
  const ssize_t n = ::read(fd_, buffer.data(), buffer.size());
  if (n > 0) {
    return {IoStatus::kOk, static_cast<std::size_t>(n), 0};
  }
  if (n == 0) {
    return {IoStatus::kHangup, 0, 0};  // O_NONBLOCK: no data is EAGAIN, 0 is end of file
  }
  const int error = errno;
  if (error == EAGAIN || error == EINTR) {
    return {IoStatus::kWouldBlock, 0, 0};
  }
  return {error == EIO || error == ENXIO || error == ENODEV ? IoStatus::kHangup : IoStatus::kError,
          0, error};
}

// NOLINTNEXTLINE(readability-make-member-function-const): moves bytes onto the port
IoResult SerialPort::write_some(std::span<const std::uint8_t> bytes) {
  const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
  if (n >= 0) {
    return {n > 0 ? IoStatus::kOk : IoStatus::kWouldBlock, static_cast<std::size_t>(n), 0};
  }
  const int error = errno;
  if (error == EAGAIN || error == EINTR) {
    return {IoStatus::kWouldBlock, 0, 0};
  }
  return {error == EIO || error == ENXIO || error == ENODEV ? IoStatus::kHangup : IoStatus::kError,
          0, error};
}

bool SerialPort::write_all(std::span<const std::uint8_t> bytes, double timeout_s) {
  const double deadline = monotonic_s() + timeout_s;
  while (!bytes.empty()) {
    const IoResult r = write_some(bytes);
    if (r.status == IoStatus::kOk) {
      bytes = bytes.subspan(r.bytes);
      continue;
    }
    if (r.status != IoStatus::kWouldBlock || monotonic_s() >= deadline) {
      return false;
    }
    pollfd pfd{fd_, POLLOUT, 0};
    ::poll(&pfd, 1, 10);
  }
  return true;
}

bool SerialPort::wait_readable(double timeout_s) {
  pollfd pfd{fd_, POLLIN, 0};
  const int ms = static_cast<int>(std::ceil(std::max(0.0, timeout_s) * 1000.0));
  return ::poll(&pfd, 1, ms) > 0;
}

std::unique_ptr<SerialPort> open_serial_port(const std::string& path, int baud) {
  std::error_code ec;
  const std::filesystem::path resolved = std::filesystem::canonical(path, ec);
  if (ec) {
    throw SerialError(path + ": " + ec.message());
  }
  const int lock_fd = lock_device(resolved);
  std::unique_ptr<SerialPort> port;
  try {
    std::string refused;
    port = try_libserialport(resolved.string(), baud, refused);
    if (!port) {
      port = std::make_unique<TermiosPort>(resolved.string(), baud, refused);
    }
  } catch (...) {
    ::close(lock_fd);
    throw;
  }
  port->adopt_lock(lock_fd);
  return port;
}

bool is_arduino_usb_id(int vid, int pid) {
  constexpr int kArduinoLlc = 0x2341;
  constexpr int kArduinoSrl = 0x2A03;
  constexpr int kWch = 0x1A86;  // CH340, on most Uno clones
  constexpr int kCh340 = 0x7523;
  return vid == kArduinoLlc || vid == kArduinoSrl || (vid == kWch && pid == kCh340);
}

std::vector<PortInfo> list_serial_ports() {
  sp_port** ports = nullptr;
  if (sp_list_ports(&ports) != SP_OK) {
    throw SerialError("cannot list serial ports: " + sp_error_text());
  }
  std::vector<PortInfo> out;
  for (sp_port** p = ports; *p != nullptr; ++p) {
    PortInfo info;
    info.name = text_or_empty(sp_get_port_name(*p));
    info.description = text_or_empty(sp_get_port_description(*p));
    switch (sp_get_port_transport(*p)) {
      case SP_TRANSPORT_USB:
        info.transport = "usb";
        sp_get_port_usb_vid_pid(*p, &info.usb_vid, &info.usb_pid);
        info.manufacturer = text_or_empty(sp_get_port_usb_manufacturer(*p));
        info.product = text_or_empty(sp_get_port_usb_product(*p));
        info.serial_number = text_or_empty(sp_get_port_usb_serial(*p));
        info.arduino = is_arduino_usb_id(info.usb_vid, info.usb_pid);
        break;
      case SP_TRANSPORT_BLUETOOTH:
        info.transport = "bluetooth";
        break;
      default:
        info.transport = "native";
        break;
    }
    out.push_back(std::move(info));
  }
  sp_free_port_list(ports);
  return out;
}

}  // namespace qbeam::daemon
