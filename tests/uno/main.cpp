// qbeam-uno: an emulated Arduino Uno running a StandardFirmata build, with the simulated ball and
// beam wired to its pins, on a pseudo-terminal that qbeamd opens as it would the real board.
//
//   qbeam-uno --firmware StandardFirmata.cpp.hex --link /tmp/qbeam-uno
//   qbeamd serve --plant firmata --serial /tmp/qbeam-uno
#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "uno/emulated_uno.hpp"

namespace {
volatile std::sig_atomic_t g_stop = 0;
void on_signal(int /*sig*/) { g_stop = 1; }
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "An emulated Arduino Uno (simavr) running StandardFirmata, with the simulated "
      "ball and beam on D9 (servo) and A0 (rail)."};
  qbeam::test::EmulatedUno::Options options;
  std::filesystem::path link;
  double ball_cm = 10.0;
  bool no_reset = false;
  std::vector<std::string> plant;
  app.add_option("--firmware", options.firmware_hex, "The firmware, Intel HEX for the ATmega328P")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--link", link, "Also point this symlink at the board's pseudo-terminal");
  app.add_option("--boot-delay-s", options.boot_delay_s,
                 "The bootloader's wait after a reset before the sketch starts")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--ball-cm", ball_cm, "Where the ball starts on the 40 cm beam")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 40.0));
  app.add_flag("--no-reset-on-open", no_reset,
               "A board whose auto-reset is cut: opening the port does not restart the sketch");
  app.add_option("--backlash-deg", options.backlash_deg,
                 "Play between the servo's horn and the beam (a bench rig's: 1-2 degrees)")
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--deadband-us", options.deadband_us,
                 "The servo ignores pulse changes smaller than this (a hobby servo's: 2-8 us)")
      ->check(CLI::Range(0.0, 50.0));
  app.add_option("--nonlinearity", options.nonlinearity,
                 "The rail's reading bows by this fraction of its span mid-rail (0.03: 3 %)")
      ->check(CLI::Range(-0.2, 0.2));
  app.add_option("--dropout-every-s", options.dropout_every_s,
                 "The wiper loses contact (reads 0 V) this often on average; 0: never")
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option("--dropout-s", options.dropout_s, "How long each dropout lasts")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--linkage", options.linkage.servo_deg_per_beam_deg,
                 "Servo degrees per degree of the beam's tilt (an L-shaped link's: 2-5)")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 10.0));
  app.add_option("--level-deg", options.linkage.servo_level_deg,
                 "The servo angle at which the beam is level")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 180.0));
  app.add_option("--set", plant,
                 "The plant behind the board, key=value of plant.* and sensor.* keys (qbeamd "
                 "params): a rig unlike the default")
      ->take_all();
  CLI11_PARSE(app, argc, argv);
  qbeam::ExperimentConfig config;
  for (const auto& assignment : plant) {
    if (assignment.rfind("plant.", 0) != 0 && assignment.rfind("sensor.", 0) != 0) {
      std::fprintf(stderr, "qbeam-uno: --set %s: only plant.* and sensor.* keys\n",
                   assignment.c_str());
      return 2;
    }
  }
  if (auto error = qbeam::experiment_params().apply(config, plant)) {
    std::fprintf(stderr, "qbeam-uno: --set %s\n", error->c_str());
    return 2;
  }
  options.reset_on_open = !no_reset;
  options.ball_start_m = ball_cm / 100.0;

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  try {
    qbeam::test::EmulatedUno uno(options, config);
    if (!link.empty()) {
      uno.link_at(link);
    }
    std::printf("%s\n", uno.path().c_str());
    std::fflush(stdout);
    long seconds = 0;
    while (g_stop == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      if (++seconds % 50 == 0) {
        std::fprintf(stderr,
                     "qbeam-uno: %.0f s emulated, %.1fx real time possible, ball %.1f cm, "
                     "servo %.0f us, %ld reports\n",
                     uno.emulated_s(), uno.time_ratio(), uno.position_m() * 100.0,
                     uno.servo_pulse_us(), uno.reports());
      }
    }
    if (!link.empty()) {
      std::filesystem::remove(link);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "qbeam-uno: %s\n", e.what());
    return 1;
  }
  return 0;
}
