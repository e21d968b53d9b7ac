// GET /api/v1/status: one snapshot of the loop, the plant, the session and the saving.
#include <algorithm>
#include <array>

#include "api_backend/backend.hpp"
#include "common/clock.hpp"
#include "common/text_format.hpp"
#include "qbeam/core/units.hpp"

#ifndef QBEAM_VERSION
#error "QBEAM_VERSION comes from CMake's PROJECT_VERSION"
#endif

namespace qbeam::daemon {
namespace {

using nlohmann::json;

template <std::size_t Buckets>
json latency_json(const rt::LatencyHistogram<Buckets>& h) {
  return json{{"samples", h.samples},
              {"p50", h.quantile_us(0.5)},
              {"p99", h.quantile_us(0.99)},
              {"p999", h.quantile_us(0.999)},
              {"max", static_cast<double>(h.max_ns) / 1e3},
              {"mean", h.mean_us()},
              {"over_range", h.overflow}};
}

json persistence_json(const PersistenceHealth& h) {
  json unsaved = json::array();
  for (const auto& item : h.unsaved) {
    unsaved.push_back(item);
  }
  const bool ok = h.ok();
  return json{{"ok", ok},
              {"state", ok ? "ok" : "failing"},
              {"since", h.failing_since.empty() ? json(nullptr) : json(h.failing_since)},
              {"last_error", h.last_error.empty() ? json(nullptr) : json(h.last_error)},
              {"unsaved", unsaved},
              {"failures", h.failures},
              {"writable", h.writable},
              {"logs_paused", h.logs_paused},
              {"reserve_kb", h.reserve_bytes / 1024.0}};
}

constexpr std::array<std::string_view, 6> kAgentEndNames{"running",        "settled",  "end_stop",
                                                         "max_iterations", "fallback", "left"};

/// The external agent's part of the status (docs/AGENTS.md).
json agent_json(const LoopStatus& st, Mode fallback) {
  const AgentEnd end = st.agent_end;
  std::string message;
  if (st.mode == Mode::kAgent) {
    message = std::string("an agent drives the beam on the ") +
              (st.agent_clock == AgentClock::kLockStep ? "lock-step" : "real") + " clock";
  } else if (end == AgentEnd::kFallback) {
    message = "the agent sent no action for " + std::to_string(st.agent_deadline_periods) +
              " periods in a row (agent.deadline_misses): " + std::string(mode_name(fallback)) +
              " took the ball";
  } else if (end == AgentEnd::kLeft && st.agent_episodes > 0) {
    message = "the agent left, or the loop left mode agent";
  }
  return json{{"connected", st.mode == Mode::kAgent},
              {"clock", st.agent_clock == AgentClock::kLockStep ? "lockstep" : "realtime"},
              {"episodes", st.agent_episodes},
              {"actions", st.agent_actions},
              {"late_actions", st.agent_late_actions},
              {"deadline_misses", st.agent_deadline_misses},
              {"fallbacks", st.agent_fallbacks},
              {"last_end", kAgentEndNames[static_cast<std::size_t>(end)]},
              {"message", message.empty() ? json(nullptr) : json(message)}};
}

}  // namespace

json ApiBackend::status() {
  const LoopStatus st = loop_.status();
  const auto& learn = loop_.config().learn;
  // While a commissioning holds the rig the loop does not run: what it published last is shown,
  // but not as a plant ready to control.
  const Commissioning& commissioning = supervisor_.commissioning();
  const bool handed_over = commissioning.handed_over();
  const int commissioning_step = commissioning.step();
  return json{
      {"version", QBEAM_VERSION},
      {"uptime_s", seconds_since(supervisor_.started_ns())},
      // Whether writes need 'Authorization: Bearer <token>' (all but POST /estop do then).
      {"writes_need_token",
       supervisor_.config().read([](const ServeConfig& c) { return !c.token.empty(); })},
      {"mode", mode_name(st.mode)},
      // The active controller's: the baselines' in pid and lqr, the learned one otherwise (what
      // the telemetry's setpoint_cm says).
      {"setpoint_cm",
       (st.mode == Mode::kPid || st.mode == Mode::kLqr ? st.setpoint_m : learn.setpoint_m) *
           kCmPerM},
      {"baseline_setpoint_cm", st.setpoint_m * kCmPerM},
      {"learned_setpoint_cm", learn.setpoint_m * kCmPerM},
      {"manual_angle_deg", st.manual_angle_rad * kDegPerRad},
      {"position_cm", st.position_m * kCmPerM},
      {"angle_deg", st.angle_rad * kDegPerRad},
      {"plant_ready", st.plant_ready && !handed_over},
      {"plant", loop_.plant().describe()},
      {"fault",
       {{"latched", st.mode == Mode::kSafe},
        {"reason", st.fault == Fault::kNone
                       ? json(nullptr)
                       : json(kFaultNames[static_cast<std::size_t>(st.fault)])}}},
      {"controllers", {{"tabular", st.has_tabular}, {"network", st.has_network}}},
      {"persistence", persistence_json(supervisor_.store().health())},
      {"loop", loop_json(st)},
      {"learning", learning_json(st)},
      {"identification",
       {{"state", kIdentificationStateNames[static_cast<std::size_t>(
                      supervisor_.identifications().state())]},
        {"recorded_periods", st.identification_rows},
        {"periods", st.identification_periods},
        {"resumed_mode", supervisor_.identifications().resumed_mode()}}},
      {"agent", agent_json(st, supervisor_.config().read(
                                   [](const ServeConfig& c) { return c.serve.agent_fallback; }))},
      {"commissioning",
       {{"state", kCommissioningStateNames[static_cast<std::size_t>(commissioning.state())]},
        {"step", commissioning_step == 0 ? json(nullptr) : json(commissioning_step)}}},
  };
}

api::Backend::SharedBody ApiBackend::status_body() {
  const BodyCache::Key key{loop_.status_version(), loop_.latency_version()};
  return status_cache_.get(key, monotonic_ns(), [this] { return status().dump(); });
}

json ApiBackend::loop_json(const LoopStatus& st) const {
  const LoopLatency latency = loop_.latency();
  const ServeFacts& facts = supervisor_.facts();
  return json{
      {"period_s", loop_.config().learn.period_s},
      {"wall_period_s", st.wall_period_s},
      {"realtime", facts.realtime},
      {"memory_locked", facts.memory_locked},
      {"memory_lock_error", facts.memory_locked ? json(nullptr) : json(facts.memory_lock_error)},
      {"pm_qos",
       {{"held", facts.pm_qos_held},
        {"cpu_dma_latency_us", facts.pm_qos_held ? json(facts.pm_qos_latency_us) : json(nullptr)},
        {"error", facts.pm_qos_held ? json(nullptr) : json(facts.pm_qos_error)}}},
      {"periods", st.periods},
      {"overruns", st.overruns},
      {"missed_periods", st.missed_periods},
      {"rejected_commands", st.rejected_commands},
      {"telemetry_drops", st.telemetry_drops},
      {"q_updates", st.q_updates},
      {"wakeup_latency_us", latency_json(latency.wakeup)},
      {"compute_time_us", latency_json(latency.compute)}};
}

namespace {

/// The gate's newest verdict: which controller it let drive, and each test's figures.
json gate_json(const std::optional<GateVerdict>& gate) {
  if (!gate) {
    return nullptr;
  }
  json tests = json::array();
  for (const auto& t : gate->tests) {
    tests.push_back(gate_test_json(t));
  }
  return json{
      {"session", gate->session},
      {"wanted", mode_name(gate->wanted)},
      {"chosen", mode_name(gate->chosen)},
      {"held_by_fallback", gate->held_by_fallback()},
      {"overridden_by", gate->overridden_by.empty() ? json(nullptr) : json(gate->overridden_by)},
      {"tests", tests}};
}

}  // namespace

json gate_test_json(const GateTest& test) {
  json failed = json::array();
  for (const double s : test.failed_starts_m) {
    failed.push_back(s * kCmPerM);
  }
  return json{{"controller", test.controller}, {"source", test.source},
              {"passed", test.passed},         {"starts", test.starts},
              {"settled", test.settled},       {"end_stops", test.end_stops},
              {"failed_starts_cm", failed}};
}

json ApiBackend::health() {
  const LoopStatus st = loop_.status();
  json problems = json::array();
  if (st.mode == Mode::kSafe) {
    problems.push_back("a fault is latched (" +
                       std::string(kFaultNames[static_cast<std::size_t>(st.fault)]) +
                       "): POST /api/v1/fault/reset once its cause is gone");
  }
  if (const std::string reason = plant_not_ready_reason(loop_); !reason.empty()) {
    problems.push_back(reason);
  }
  const std::int64_t heartbeat = loop_.heartbeat_ns();
  const double quiet_s = heartbeat > 0 ? seconds_since(heartbeat) : 0.0;
  if (quiet_s > std::max(4.0 * st.wall_period_s, 0.5)) {
    problems.push_back("the control loop has not finished a period for " +
                       daemon::fixed(quiet_s, 2) + " s");
  }
  return json{{"ok", problems.empty()}, {"problems", problems}};
}

json ApiBackend::learning_json(const LoopStatus& st) const {
  json session = nullptr;
  json ended = json::array();
  if (const auto last = supervisor_.session_log().last_with_trials()) {
    session = session_json(last->first);
    for (const auto& t : last->second) {
      ended.push_back(json{{"trial", t.trial}, {"iterations", t.iterations}, {"ended", t.ended}});
    }
  }
  const bool learning = st.mode == Mode::kLearn;
  json placement = nullptr;
  if (learning && st.placement != PlacementState::kNone) {
    const std::string target = fixed(st.placement_target_m * kCmPerM, 1) + " cm";
    const int attempts = loop_.config().learn.placement_attempts;
    std::string message;
    switch (st.placement) {
      case PlacementState::kPlacing:
        message = "placing the ball at " + target + " with the baseline (attempt " +
                  std::to_string(st.placement_attempt) + " of " + std::to_string(attempts) + ")";
        break;
      case PlacementState::kWaiting:
        message = "put the ball at " + target +
                  ", then POST /api/v1/trials/continue to start trial " +
                  std::to_string(st.trial + 1);
        break;
      case PlacementState::kPaused:
        message = "paused: the ball did not come to rest at " + target + " in " +
                  std::to_string(attempts) + " attempts of " +
                  fixed(loop_.config().learn.placement_timeout_s, 0) + " s; " +
                  (st.placement_levelled
                       ? "the baseline does not hold this rig (it let the ball reach an end "
                         "stop), so the beam is level"
                       : "the baseline holds it") +
                  "; POST /api/v1/trials/continue tries again";
        break;
      case PlacementState::kNone:
        break;
    }
    placement = json{{"state", kPlacementStateNames[static_cast<std::size_t>(st.placement)]},
                     {"target_cm", st.placement_target_m * kCmPerM},
                     {"attempt", st.placement_attempt},
                     {"attempts", attempts},
                     {"elapsed_s", st.placement_elapsed_s},
                     {"levelled", st.placement_levelled},
                     {"message", message}};
  }
  return json{{"active", learning},
              {"placement", placement},
              {"session", session},
              {"trial", learning ? json(st.trial + 1) : json(nullptr)},
              {"trials", st.trials},
              {"iteration", st.iteration},
              {"max_iterations", st.max_iterations},
              {"settle_iterations", st.settle_iterations},
              {"settled_trials", st.settled_trials},
              {"ended", ended},
              {"sessions_completed", st.sessions_completed},
              {"gate", gate_json(supervisor_.sessions().gate())}};
}

}  // namespace qbeam::daemon
