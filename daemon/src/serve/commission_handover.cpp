#include "serve/commission_handover.hpp"

#include <chrono>

#include "common/child_process.hpp"
#include "common/clock.hpp"
#include "common/error.hpp"
#include "common/log.hpp"
#include "supervisor/sd_notifier.hpp"

namespace qbeam::daemon {

int run_commissioning(const sigset_t& signals, Supervisor& supervisor,
                      const CommissionRequest& request, const ServeOptions& options,
                      const ServeConfig& config) {
  Commissioning& record = supervisor.commissioning();
  const std::vector<std::string> args = Commissioning::command_args(
      request, config.serial, config.state_dir, options.config_file, options.assignments);
  std::optional<ChildProcess> child;
  try {
    child.emplace(args, 40, [&record](const std::string& line) {
      record.line(line);
      log(kLogInfo, "commissioning | " + line);
    });
  } catch (const Error& e) {
    record.line(std::string("commission: could not start: ") + e.what());
    record.ended(1);
    return 0;
  }
  record.running();
  SdNotifier::status("commissioning the rig (GET /api/v1/commissioning)");
  int exit_signal = 0;
  std::int64_t fed_ns = 0;
  for (;;) {
    timespec tick{0, 50'000'000};
    const int sig = sigtimedwait(&signals, nullptr, &tick);
    if (sig == SIGTERM || sig == SIGINT) {
      exit_signal = sig;
      record.ask_stop(sig == SIGTERM ? "SIGTERM" : "SIGINT");
    }
    if (const std::optional<int> status = child->exited()) {
      record.ended(*status);
      break;
    }
    if (record.stop_asked()) {
      // The command levels the beam as it stops: its rig daemon's shutdown, or the excitation's.
      record.ended(child->stop(std::chrono::seconds(30)) == 0 ? 0 : 1);
      break;
    }
    if (const std::int64_t now = monotonic_ns(); now - fed_ns > 1'000'000'000) {
      SdNotifier::feed_watchdog();
      fed_ns = now;
    }
  }
  const nlohmann::json outcome = record.describe();
  log(kLogInfo, "commissioning " + outcome.at("state").get<std::string>() +
                    (outcome.at("stopped_by").is_string()
                         ? " (by " + outcome.at("stopped_by").get<std::string>() + ")"
                         : std::string()));
  return exit_signal;
}

}  // namespace qbeam::daemon
