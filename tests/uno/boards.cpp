#include <memory>

#include "support/board.hpp"
#include "support/build_paths.hpp"
#include "support/fake_arduino.hpp"
#include "uno/emulated_uno.hpp"

namespace qbeam::test {

std::unique_ptr<Board> make_board(BoardKind kind, const BoardOptions& options) {
  if (kind == BoardKind::fake) {
    FakeArduino::Options fake;
    fake.banner = options.resets_on_open;
    fake.boot_delay_s = options.fake_boot_delay_s;
    fake.ball_start_m = options.ball_start_m;
    fake.linkage = options.linkage;
    return std::make_unique<FakeArduino>(fake, options.config);
  }
  EmulatedUno::Options uno;
  uno.firmware_hex =
      std::filesystem::path(source_dir()) / "tests/uno/firmware/StandardFirmata-2.4-uno.hex";
  uno.reset_on_open = options.resets_on_open;
  uno.ball_start_m = options.ball_start_m;
  uno.backlash_deg = options.flaws.backlash_deg;
  uno.deadband_us = options.flaws.deadband_us;
  uno.nonlinearity = options.flaws.nonlinearity;
  uno.dropout_every_s = options.flaws.dropout_every_s;
  uno.dropout_s = options.flaws.dropout_s;
  uno.linkage = options.linkage;
  return std::make_unique<EmulatedUno>(uno, options.config);
}

}  // namespace qbeam::test
