#include "commands/rig_excitation.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <ctime>
#include <nlohmann/json.hpp>
#include <ostream>
#include <thread>

#include "common/blocked_signals.hpp"
#include "common/clock.hpp"
#include "common/error.hpp"
#include "common/text_format.hpp"
#include "plant/firmata/firmata_plant.hpp"
#include "rt/thread.hpp"

namespace qbeam::daemon {
namespace {

/// The saved calibration, or the default one (said on `out`): a wrong map moves the beam wrong,
/// so one that does not load ends the command.
Calibration rig_calibration(const ServeConfig& config, bool& saved, std::ostream& out) {
  const ExperimentConfig& experiment = config.experiment;
  const std::filesystem::path file = std::filesystem::path(config.state_dir) / "calibration.json";
  std::optional<Calibration> loaded;
  try {
    loaded =
        load_calibration(file, experiment.plant.beam_length_m, experiment.plant.angle_limit_rad);
  } catch (const std::exception& e) {
    throw UsageError{std::string("calibration: ") + e.what()};
  }
  saved = loaded.has_value();
  if (!saved) {
    out << "no calibration.json in " << config.state_dir
        << ": using 0-1023 over the beam and the servo level at 90 degrees (qbeamd calibrate "
           "first on a real rig)\n";
  }
  return loaded.value_or(default_calibration(experiment.plant.beam_length_m));
}

/// What came up, read while the link is (the answer has no board once it is down): the board's
/// name and its reporting interval, into `result`.
void describe_board(const FirmataPlant& rig, RigRecord& result) {
  const nlohmann::json described = rig.describe();
  const nlohmann::json board = described.value("board", nlohmann::json::object());
  result.board = board.value("firmware", std::string("a board")) + " " +
                 board.value("firmware_version", std::string()) + " over " +
                 (described.value("backend", nlohmann::json()).is_string()
                      ? described.at("backend").get<std::string>()
                      : std::string("the serial port"));
  result.sampling_interval_s = board.value("sampling_interval_ms", 0.0) / 1000.0;
}

/// Before the record: the LQR alone, one period at a time (`next_period` waits for the next),
/// until the ball has rested mid-beam, the rig faulted (`fault`), `stop` or the timeout; the
/// periods it took.
template <class NextPeriod>
int centre_ball(FirmataPlant& rig, Excitation& excitation, NextPeriod&& next_period,
                const std::atomic<bool>& stop, Fault& fault) QBEAM_REQUIRES(rt::loop_thread) {
  int periods = 0;
  for (; !stop && !excitation.centred() && periods < excitation.centre_timeout_periods();
       ++periods) {
    next_period();
    const Measurement m = rig.read();
    if (rig.fault() != Fault::kNone) {
      fault = rig.fault();
      break;
    }
    rig.write(excitation.centre(m));
  }
  return periods;
}

/// A record of a rig that came up but is not whole: the fault, the ball never at rest mid-beam,
/// or a signal, named.
void throw_unless_whole(const ExcitationParams& params, std::size_t recorded, Fault fault,
                        bool centred, bool stop) {
  const std::string after = fixed(static_cast<double>(recorded) * params.period_s, 1) + " s";
  if (fault != Fault::kNone) {
    throw SerialError{"identify: the rig faulted after " + after + ": " +
                      std::string(kFaultNames[static_cast<std::size_t>(fault)]) +
                      " (level commanded; nothing saved)"};
  }
  if (!centred && !stop) {
    throw SerialError{"identify: the LQR did not bring the ball to rest within " +
                      fixed(params.centre_tolerance_m * kCmPerM, 0) + " cm of the middle in " +
                      fixed(params.centre_timeout_s, 0) +
                      " s (level commanded; nothing recorded): is the ball on the beam, and the "
                      "calibration's sign right?"};
  }
  if (stop) {
    throw UsageError{"identify: stopped after " + after +
                     " (the beam was levelled; nothing saved)"};
  }
}

}  // namespace

RigRecord record_excitation_on_rig(const ServeConfig& config, const ExcitationParams& params,
                                   double connect_timeout_s, std::ostream& out) {
  const BlockedSignals signals{SIGINT, SIGTERM};
  RigRecord result;
  result.calibration = rig_calibration(config, result.saved_calibration, out);
  const Calibration& calibration = result.calibration;
  out << "connecting to " << config.serial << " (the board resets; a few seconds)...\n"
      << std::flush;
  FirmataPlant rig(config.serial, config.rig, config.experiment, calibration);
  rig.start(link_priority(config.serve));

  Excitation excitation(params, config.experiment.plant, config.experiment.sensor);
  const int periods = excitation.periods();
  IdentRecord& record = result.record;
  record.period_s = params.period_s;
  record.position_m.reserve(static_cast<std::size_t>(periods));
  record.command_rad.reserve(static_cast<std::size_t>(periods));

  // The thread reads the rig every period from the start, as serve's loop does: the plant
  // comes up (linked, a report read) only when read.
  const auto period_ns = static_cast<std::int64_t>(std::llround(params.period_s * 1e9));
  const auto connect_periods = static_cast<int>(std::ceil(connect_timeout_s / params.period_s));
  Fault fault = Fault::kNone;
  bool came_up = false;
  bool centred = false;
  std::atomic<bool> up{false};
  std::atomic<bool> stop{false};
  std::atomic<bool> done{false};
  rt::FifoThread thread(
      {"qbeam-identify", "excitation", config.serve.rt_priority, config.serve.cpu}, [&] {
        const OnThread on_loop(rt::loop_thread);  // this thread alone drives the rig
        std::int64_t next_ns = monotonic_ns();
        auto next_period = [&] {
          const timespec at = to_timespec(next_ns);
          clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &at, nullptr);
          const std::int64_t late_ns = monotonic_ns() - next_ns;
          next_ns += period_ns;
          return late_ns;
        };
        for (int k = 0; k < connect_periods && !stop && !came_up; ++k) {
          next_period();
          (void)rig.read();
          came_up = rig.ready();
        }
        up = came_up;
        // The ball to rest at the middle first: not recorded, not counted as late.
        if (came_up) {
          result.centring_s =
              static_cast<double>(centre_ball(rig, excitation, next_period, stop, fault)) *
              params.period_s;
        }
        centred = excitation.centred();
        result.centring_boost = excitation.boost();
        const double length_m = config.experiment.plant.beam_length_m;
        for (int k = 0; came_up && centred && fault == Fault::kNone && k < periods && !stop; ++k) {
          const std::int64_t late_ns = next_period();
          if (late_ns * 10 > period_ns) {
            ++result.late_periods;
          }
          result.worst_late_s = std::max(result.worst_late_s, static_cast<double>(late_ns) * 1e-9);
          const Measurement m = rig.read();
          if (rig.fault() != Fault::kNone) {
            fault = rig.fault();
            break;
          }
          const double command_rad = excitation.command(m);
          rig.write(command_rad);
          if (m.position_m < kEndStopMarginM || m.position_m > length_m - kEndStopMarginM) {
            ++result.end_stop_readings;
          }
          record.position_m.push_back(m.position_m);
          record.command_rad.push_back(command_rad);
        }
        rig.write(0.0);  // level
        done = true;
      });
  bool announced = false;
  while (!done) {
    if (signals.wait(0.05) != 0) {
      stop = true;
    }
    if (up && !announced) {
      announced = true;
      describe_board(rig, result);
      out << "excitation: the LQR brings the ball to rest at the middle, then "
          << fixed(params.duration_s, 0) << " s at " << shortest(params.period_s)
          << " s; the ball stays within " << fixed(params.excursion_m * kCmPerM, 0)
          << " cm of the middle (Ctrl-C levels the beam and stops)\n"
          << std::flush;
    }
  }
  result.realtime = thread.realtime();
  thread.join();
  if (!rig.drain_output(1.0)) {
    out << "the beam may not be level: the last command did not leave the port\n";
  }
  if (!came_up) {
    const std::string why = rig.health().last_error;
    throw stop ? Error{"identify: stopped before the rig on " + config.serial + " came up", 2}
               : Error{"identify: the rig on " + config.serial + " did not come up in " +
                           fixed(connect_timeout_s, 0) + " s" + (why.empty() ? "" : ": " + why),
                       1};
  }
  throw_unless_whole(params, record.position_m.size(), fault, centred, stop);
  return result;
}

}  // namespace qbeam::daemon
