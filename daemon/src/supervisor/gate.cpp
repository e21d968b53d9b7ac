#include "supervisor/gate.hpp"

#include "common/text_format.hpp"
#include "qbeam/core/experiment.hpp"
#include "qbeam/core/network_controller.hpp"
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

std::string GateTest::summary() const {
  std::string line = controller + " (" + source + ")" + (passed ? " passed" : " FAILED") +
                     " (settled from " + std::to_string(settled) + " of " + std::to_string(starts) +
                     " starts";
  if (end_stops > 0) {
    line += ", at an end stop from " + std::to_string(end_stops);
  }
  if (!failed_starts_m.empty()) {
    line += "; failed from";
    for (const double s : failed_starts_m) {
      line += " " + fixed(s * kCmPerM, 0);
    }
    line += " cm";
  }
  return line + ")";
}

std::string GateVerdict::summary(const std::string& instead) const {
  std::string line = "gate:";
  for (const auto& t : tests) {
    line += " " + t.summary() + ";";
  }
  if (!instead.empty()) {
    return line + " " + instead;
  }
  line += held_by_fallback() ? " " + std::string(mode_name(wanted)) + " is not switched to; " +
                                   std::string(mode_name(chosen)) + " holds the ball"
                             : " switching to " + std::string(mode_name(chosen));
  return line;
}

namespace {

GateTest test_controller(const ExperimentConfig& config, const LearningSpace& space,
                         Controller& controller, const char* name, std::string source) {
  const GateResult g = gate_test(config, space, controller, name);  // the rule is core's
  GateTest t;
  t.controller = name;
  t.source = std::move(source);
  t.passed = g.passed;
  t.starts = g.starts;
  t.settled = g.settled;
  t.end_stops = g.end_stops;
  t.failed_starts_m = g.failed_starts_m;
  return t;
}

}  // namespace

GateTest gate_tabular(const ExperimentConfig& config, const TabularPolicy& policy,
                      std::string source) {
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  TabularController tabular(space, policy);
  return test_controller(config, space, tabular, "tabular", std::move(source));
}

GateTest gate_network(const ExperimentConfig& config, const Mlp& network, std::string source) {
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  NetworkController net = make_network_controller(config, network);
  return test_controller(config, space, net, "network", std::move(source));
}

std::vector<GateTest> run_gate(const ExperimentConfig& config, const TabularPolicy& policy,
                               const Mlp& network, const std::string& source) {
  return {gate_tabular(config, policy, source), gate_network(config, network, source)};
}

void GateRecord::set(GateVerdict verdict) {
  const MutexLock lock(mutex_);
  verdict_ = std::move(verdict);
}

void GateRecord::forget(std::string_view controller) {
  const MutexLock lock(mutex_);
  if (verdict_) {
    std::erase_if(verdict_->tests, [&](const GateTest& t) { return t.controller == controller; });
  }
}

void GateRecord::chose(Mode mode) {
  const MutexLock lock(mutex_);
  if (verdict_) {
    verdict_->chosen = mode;
  }
}

void GateRecord::overridden(std::string asked) {
  const MutexLock lock(mutex_);
  if (verdict_) {
    verdict_->overridden_by = std::move(asked);
  }
}

void GateRecord::replace(GateTest test) {
  const MutexLock lock(mutex_);
  if (!verdict_) {
    verdict_ = GateVerdict{};  // no session tested anything: the wanted and chosen modes stay idle
  }
  auto& tests = verdict_->tests;
  std::erase_if(tests, [&](const GateTest& t) { return t.controller == test.controller; });
  tests.push_back(std::move(test));
}

std::optional<GateVerdict> GateRecord::get() const {
  const MutexLock lock(mutex_);
  return verdict_;
}

}  // namespace qbeam::daemon
