// The serial layer on pseudo-terminals and on things that are not ports.
#include "plant/firmata/serial_port.hpp"

#include <gtest/gtest.h>
#include <pty.h>
#include <unistd.h>

#include <fstream>

#include "support/temp_dir.hpp"

namespace qbeam::daemon {
namespace {

class SerialPortTest : public test::TempDirTest {};

std::string error_of(const std::string& path) {
  try {
    open_serial_port(path, 57600);
  } catch (const SerialError& e) {
    return e.what();
  }
  return "opened";
}

TEST_F(SerialPortTest, APtyGoesThroughTermiosAndSaysWhy) {
  int master = -1;
  int slave = -1;
  ASSERT_EQ(openpty(&master, &slave, nullptr, nullptr, nullptr), 0);
  std::array<char, 128> name{};
  ASSERT_EQ(ttyname_r(slave, name.data(), name.size()), 0);
  ::close(slave);
  const auto port = open_serial_port(name.data(), 57600);
  EXPECT_EQ(port->backend(), "termios");
  EXPECT_NE(port->fallback_reason().find("libserialport"), std::string::npos);
  std::array<std::uint8_t, 16> buffer{};
  EXPECT_EQ(port->read_some(buffer).status, IoStatus::kWouldBlock);  // empty is not a hang-up
  const std::array<std::uint8_t, 3> bytes{0xE0, 0x01, 0x02};
  ASSERT_EQ(::write(master, bytes.data(), bytes.size()), 3);
  ASSERT_TRUE(port->wait_readable(1.0));
  const IoResult r = port->read_some(buffer);
  EXPECT_EQ(r.status, IoStatus::kOk);
  EXPECT_EQ(r.bytes, 3U);
  ASSERT_TRUE(port->write_all(bytes, 1.0));
  std::array<std::uint8_t, 16> echo{};
  EXPECT_EQ(::read(master, echo.data(), echo.size()), 3);  // raw: no echo, no translation
  ::close(master);
  EXPECT_EQ(port->read_some(buffer).status, IoStatus::kHangup);
  EXPECT_EQ(port->write_some(bytes).status, IoStatus::kHangup);
}

TEST_F(SerialPortTest, WhatIsNotAPortIsNamed) {
  EXPECT_NE(error_of((dir_ / "missing").string()).find("missing"), std::string::npos);
  { std::ofstream(dir_ / "file") << "x"; }
  EXPECT_NE(error_of((dir_ / "file").string()).find("not a terminal"), std::string::npos);
}

TEST_F(SerialPortTest, ArduinoUsbIdsAreRecognised) {
  EXPECT_TRUE(is_arduino_usb_id(0x2341, 0x0043));  // Uno R3
  EXPECT_TRUE(is_arduino_usb_id(0x2A03, 0x0043));  // arduino.org Uno
  EXPECT_TRUE(is_arduino_usb_id(0x1A86, 0x7523));  // CH340 clones
  EXPECT_FALSE(is_arduino_usb_id(0x1A86, 0x5523));
  EXPECT_FALSE(is_arduino_usb_id(0x0403, 0x6001));  // an FTDI adapter
}

}  // namespace
}  // namespace qbeam::daemon
