// GET /metrics and the telemetry the API streams.
#include <algorithm>
#include <array>
#include <cstdio>

#include "api_backend/backend.hpp"
#include "qbeam/api/metrics_writer.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {

namespace {

std::string sample_json(const TelemetrySample& s) {
  std::array<char, 320> text{};
  const int n = std::snprintf(
      text.data(), text.size(),
      "{\"seq\":%llu,\"t_s\":%.4f,\"position_cm\":%.3f,\"velocity_cm_s\":%.3f,"
      "\"angle_deg\":%.3f,\"setpoint_cm\":%.3f,\"mode\":\"%s\",\"trial\":%d,\"iteration\":%d}",
      static_cast<unsigned long long>(s.sequence), s.time_s, s.position_m * kCmPerM,  // NOLINT
      s.velocity_m_s * kCmPerM, s.angle_rad * kDegPerRad, s.setpoint_m * kCmPerM,
      mode_name(s.mode).data(), s.trial >= 0 ? s.trial + 1 : 0, s.iteration);
  return {text.data(), static_cast<std::size_t>(std::max(n, 0))};
}

}  // namespace

std::vector<api::TelemetryEvent> ApiBackend::telemetry(std::optional<std::uint64_t> after,
                                                       std::size_t limit,
                                                       std::chrono::milliseconds wait) {
  const std::vector<TelemetrySample> picked = supervisor_.history().after(after, limit, wait);
  std::vector<api::TelemetryEvent> out;
  out.reserve(picked.size());
  for (const auto& s : picked) {
    out.push_back(api::TelemetryEvent{s.sequence, sample_json(s)});
  }
  return out;
}

std::uint64_t ApiBackend::newest_sequence() { return supervisor_.history().newest_sequence(); }

void ApiBackend::write_metrics(api::MetricsWriter& out) {
  const LoopStatus st = loop_.status();
  const LoopLatency latency = loop_.latency();
  constexpr std::array<double, 13> kBoundsUs{1,   2,   5,    10,   20,   50,   100,
                                             200, 500, 1000, 2000, 5000, 10000};
  auto histogram = [&](const char* name, const char* help, const auto& h) {
    const std::size_t buckets = h.counts.size();
    std::array<double, kBoundsUs.size()> bounds_s{};
    std::array<std::uint64_t, kBoundsUs.size()> cumulative{};
    std::size_t used = 0;
    std::uint64_t seen = 0;
    std::size_t bucket = 0;
    for (const double bound_us : kBoundsUs) {
      // Bucket b holds [b, b + 1) µs: below `bound_us` are buckets 0 … bound_us − 1.
      if (static_cast<std::size_t>(bound_us) > buckets) {
        break;  // beyond this histogram's range: +Inf (all samples) covers it
      }
      while (bucket < static_cast<std::size_t>(bound_us)) {
        seen += h.counts[bucket++];
      }
      bounds_s[used] = bound_us / 1e6;
      cumulative[used++] = seen;
    }
    out.histogram(name, help, std::span(bounds_s.data(), used), std::span(cumulative.data(), used),
                  h.samples, static_cast<double>(h.sum_ns) / 1e9);
  };
  histogram("qbeam_loop_wakeup_latency_seconds",
            "Control loop: from the period's deadline to the thread running.", latency.wakeup);
  histogram("qbeam_loop_compute_seconds", "Control loop: one period's work, from wake-up to done.",
            latency.compute);
  out.counter("qbeam_loop_periods_total", "Control periods run.", static_cast<double>(st.periods));
  out.counter("qbeam_loop_overruns_total", "Periods whose work ended after the next deadline.",
              static_cast<double>(st.overruns));
  out.counter("qbeam_loop_missed_periods_total", "Periods skipped to catch up after an overrun.",
              static_cast<double>(st.missed_periods));
  out.counter("qbeam_loop_rejected_commands_total", "Commands the loop refused or could not queue.",
              static_cast<double>(st.rejected_commands));
  out.counter("qbeam_telemetry_drops_total",
              "Telemetry samples lost because housekeeping fell behind.",
              static_cast<double>(st.telemetry_drops));
  const PlantHealth plant = loop_.plant().health();
  out.counter("qbeam_serial_errors_total",
              "Serial read/write failures and hang-ups (0 on the simulated plant).",
              static_cast<double>(plant.serial_errors));
  out.counter("qbeam_serial_decode_errors_total",
              "Firmata bytes dropped: cut messages, stray bytes, oversized sysex.",
              static_cast<double>(plant.decode_errors));
  out.counter("qbeam_serial_connects_total", "Completed Firmata handshakes.",
              static_cast<double>(plant.connects));
  out.counter("qbeam_plant_samples_total", "Sensor reports received from the rig.",
              static_cast<double>(plant.samples));
  out.gauge("qbeam_plant_link_up", "1 while the rig's link is up (always 1 on the simulation).",
            plant.link == LinkState::kUp ? 1.0 : 0.0);
  out.gauge("qbeam_plant_sample_age_seconds", "Age of the newest sensor report (the rig).",
            plant.sample_age_s);
  out.family("qbeam_trials_total", "counter", "Learning trials ended, by how they ended.");
  out.sample("qbeam_trials_total", "ended=\"settled\"",
             static_cast<double>(st.trials_settled_total));
  out.sample("qbeam_trials_total", "ended=\"max_iterations\"",
             static_cast<double>(st.trials_max_iterations_total));
  out.counter("qbeam_agent_actions_total", "External agent's actions applied, fresh or late.",
              static_cast<double>(st.agent_actions));
  out.counter("qbeam_agent_late_actions_total",
              "External agent's actions applied a period after the one they were for.",
              static_cast<double>(st.agent_late_actions));
  out.counter("qbeam_agent_deadline_misses_total",
              "Periods of an external agent's episode without an action to apply.",
              static_cast<double>(st.agent_deadline_misses));
  out.counter("qbeam_agent_fallbacks_total",
              "Times agent.deadline_misses handed the ball to the fallback.",
              static_cast<double>(st.agent_fallbacks));
  out.counter("qbeam_q_updates_total", "Q-table updates (eq. 8) since start.",
              static_cast<double>(st.q_updates));
  out.counter("qbeam_learning_sessions_total", "Learning sessions started.",
              static_cast<double>(st.sessions_started));
  if (const auto gate = supervisor_.sessions().gate()) {
    out.family("qbeam_gate_passed", "gauge",
               "1 if the learned controller passed the gate at its session's end, 0 if it failed.");
    for (const auto& t : gate->tests) {
      out.sample("qbeam_gate_passed", "controller=\"" + t.controller + "\"", t.passed ? 1.0 : 0.0);
    }
    out.gauge("qbeam_gate_fallback",
              "1 if the newest session's end switched to the gate's fallback in place of the "
              "learned controller that failed.",
              gate->held_by_fallback() ? 1.0 : 0.0);
  }
  out.family("qbeam_mode", "gauge", "The loop's mode: 1 for the current one.");
  for (std::size_t m = 0; m < kModeNames.size(); ++m) {
    out.sample("qbeam_mode", "mode=\"" + std::string(kModeNames[m]) + "\"",
               static_cast<std::size_t>(st.mode) == m ? 1.0 : 0.0);
  }
  out.gauge("qbeam_fault_latched", "1 while the loop is latched in safe.",
            st.mode == Mode::kSafe ? 1.0 : 0.0);
  out.gauge("qbeam_ball_position_meters", "Measured ball position along the beam.", st.position_m);
  out.gauge("qbeam_beam_angle_radians", "Commanded beam angle.", st.angle_rad);
  const ServeFacts& facts = supervisor_.facts();
  out.gauge("qbeam_realtime", "1 when the control thread runs SCHED_FIFO.",
            facts.realtime ? 1.0 : 0.0);
  out.gauge("qbeam_memory_locked", "1 if mlockall succeeded (the loop cannot page-fault).",
            facts.memory_locked ? 1.0 : 0.0);
  out.gauge("qbeam_pm_qos_held",
            "1 while the daemon holds its PM QoS request (/dev/cpu_dma_latency).",
            facts.pm_qos_held ? 1.0 : 0.0);
  out.gauge("qbeam_cpu_dma_latency_seconds",
            "The CPU wake-up latency bound the daemon's PM QoS request holds (-1 when none).",
            facts.pm_qos_held ? facts.pm_qos_latency_us / 1e6 : -1.0);
  const PersistenceHealth persistence = supervisor_.store().health();
  out.counter("qbeam_persist_failures_total",
              "Writes to the state directory that failed (Q, network, sessions, trial logs).",
              static_cast<double>(persistence.failures));
  out.gauge("qbeam_persistence_ok",
            "1 while everything is being saved; 0 while a file's last write failed, trial logs "
            "are paused for space, or the state directory is not writable.",
            persistence.ok() ? 1.0 : 0.0);
}

}  // namespace qbeam::daemon
