#include "supervisor/gate.hpp"

#include "common/text_format.hpp"
#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/sweep.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {

const GateTest* GateVerdict::test_of(Mode mode) const {
  const std::string_view name = mode_name(mode);
  for (const auto& t : tests) {
    if (t.controller == name) {
      return &t;
    }
  }
  return nullptr;
}

std::string GateVerdict::summary() const {
  std::string line = "gate:";
  for (const auto& t : tests) {
    line += " " + t.controller + (t.passed ? " passed" : " FAILED") + " (settled from " +
            std::to_string(t.settled) + " of " + std::to_string(t.starts) + " starts";
    if (t.end_stops > 0) {
      line += ", at an end stop from " + std::to_string(t.end_stops);
    }
    if (!t.failed_starts_m.empty()) {
      line += "; failed from";
      for (const double s : t.failed_starts_m) {
        line += " " + fixed(s * kCmPerM, 0);
      }
      line += " cm";
    }
    line += ");";
  }
  line += held_by_fallback() ? " " + std::string(mode_name(wanted)) + " is not switched to; " +
                                   std::string(mode_name(chosen)) + " holds the ball"
                             : " switching to " + std::string(mode_name(chosen));
  return line;
}

std::vector<GateTest> run_gate(const ExperimentConfig& config, const TabularPolicy& policy,
                               const Mlp& network) {
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  TabularController tabular(space, policy);
  NetworkController net(network, config.learn.action_limit_rad);
  const std::array<std::pair<const char*, Controller*>, 2> controllers{
      {{"tabular", &tabular}, {"network", &net}}};
  std::vector<GateTest> tests;
  for (const auto& [name, controller] : controllers) {
    GateTest t;
    t.controller = name;
    for (const double start : sweep_starts_m(config)) {
      const ControllerEvaluation e = evaluate_controller(config, space, *controller, name, start);
      ++t.starts;
      const bool ok = e.goal_band.settled && !e.reached_end_stop;
      t.settled += e.goal_band.settled ? 1 : 0;
      t.end_stops += e.reached_end_stop ? 1 : 0;
      if (!ok) {
        t.failed_starts_m.push_back(start);
      }
    }
    t.passed = t.failed_starts_m.empty();
    tests.push_back(std::move(t));
  }
  return tests;
}

void GateRecord::set(GateVerdict verdict) {
  const std::lock_guard lock(mutex_);
  verdict_ = std::move(verdict);
}

void GateRecord::forget(std::string_view controller) {
  const std::lock_guard lock(mutex_);
  if (verdict_) {
    std::erase_if(verdict_->tests, [&](const GateTest& t) { return t.controller == controller; });
  }
}

std::optional<GateVerdict> GateRecord::get() const {
  const std::lock_guard lock(mutex_);
  return verdict_;
}

}  // namespace qbeam::daemon
