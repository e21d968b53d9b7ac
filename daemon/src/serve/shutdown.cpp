#include "serve/shutdown.hpp"

#include <chrono>
#include <thread>

#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"

namespace qbeam::daemon {

int housekeep_until_signal(const sigset_t& signals, Supervisor& supervisor, double duration_s,
                           double wall_period_s, const std::function<void()>& reload) {
  const std::int64_t started = monotonic_ns();
  const auto duration_ns = static_cast<std::int64_t>(duration_s * 1e9);
  while (true) {
    timespec tick{0, 10'000'000};
    const int sig = sigtimedwait(&signals, nullptr, &tick);
    if (sig == SIGTERM || sig == SIGINT) {
      return sig;
    }
    if (sig == SIGHUP) {
      reload();
    }
    const std::int64_t now = monotonic_ns();
    if (duration_ns > 0 && now - started >= duration_ns) {
      return 0;
    }
    supervisor.tick(now, wall_period_s);
    if (supervisor.commissioning().state() == CommissioningState::kStarting) {
      return kCommissionAsked;
    }
  }
}

void level_and_stop(LoopHandle& loop, rt::FifoThread& thread, FirmataPlant* rig,
                    double wall_period_s) {
  // Idle is refused in safe, which holds the beam level already.
  const std::uint64_t ticket = loop.post(cmd::SetMode{Mode::kIdle});
  const auto bound = std::chrono::duration<double>(2 * wall_period_s + 0.5);
  const auto deadline = std::chrono::steady_clock::now() + bound;
  bool levelled = false;
  while (!levelled && std::chrono::steady_clock::now() < deadline) {
    const LoopStatus st = loop.status();
    levelled = (ticket == 0 || st.applied_ticket >= ticket) && st.angle_rad == 0.0 &&
               (st.mode == Mode::kIdle || st.mode == Mode::kSafe) && st.angle_delivered;
    if (!levelled) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  loop.request_stop();
  thread.join();
  if (rig != nullptr && levelled) {
    levelled = rig->drain_output(0.5);
  }
  if (!levelled) {
    log(kLogWarning, std::string("shutdown: the beam could not be levelled within ") +
                         fixed(bound.count(), 2) + " s" +
                         (rig != nullptr && !rig->link_up() ? " (the rig's link is down)" : ""));
  }
}

}  // namespace qbeam::daemon
