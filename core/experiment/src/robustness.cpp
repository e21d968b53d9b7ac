#include "qbeam/core/robustness.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <utility>

#include "qbeam/core/learning_space.hpp"
#include "qbeam/core/lqr_controller.hpp"
#include "qbeam/core/network_controller.hpp"
#include "qbeam/core/network_fit.hpp"
#include "qbeam/core/network_refine.hpp"
#include "qbeam/core/pid_controller.hpp"
#include "qbeam/core/policy.hpp"
#include "qbeam/core/random.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam {
namespace {

/// The per-rig refinements' random streams, one per grid point from here on (the experiment's
/// own streams are the small numbers).
constexpr std::uint64_t kRigRefineStream = 1000;
/// The per-rig refits' (their fresh starts), likewise.
constexpr std::uint64_t kRigRefitStream = 2000;

}  // namespace

std::vector<RobustnessPoint> robustness_grid() {
  std::vector<RobustnessPoint> grid;
  grid.reserve(96);
  for (const double period : {0.3192, 0.02}) {
    for (const double c : {0.2, 0.5, 2.0, 10.0}) {
      for (const double mu_cm : {0.0, 10.0, 25.0, 40.0}) {
        for (const double tau : {0.02, 0.05, 0.1}) {
          grid.push_back({c, mu_cm * kMPerCm, tau, period});
        }
      }
    }
  }
  return grid;
}

ExperimentConfig robustness_config(const ExperimentConfig& nominal, const RobustnessPoint& point) {
  ExperimentConfig config = nominal;
  config.plant.viscous_friction_per_s = point.viscous_per_s;
  config.plant.coulomb_friction_m_s2 = point.rolling_m_s2;
  config.plant.breakaway_friction_m_s2 =
      std::max(nominal.plant.breakaway_friction_m_s2, point.rolling_m_s2);
  config.plant.servo_time_constant_s = point.servo_time_constant_s;
  config.learn.period_s = point.period_s;
  config.learn.settle_iterations = static_cast<int>(std::ceil(3.0 / point.period_s));
  config.eval.iterations = static_cast<int>(std::ceil(38.0 / point.period_s));
  config.eval.band_fraction = 0.01 / config.plant.beam_length_m;  // ±1 cm
  return config;
}

double robustness_limit_s(double period_s) { return period_s < 0.1 ? 3.0 : 8.0; }

bool meets_robustness_target(const ControllerEvaluation& evaluation, double period_s) {
  const StepMetrics& m = evaluation.tight_band;
  return m.settled && m.settling_time_s < robustness_limit_s(period_s) &&
         !evaluation.reached_end_stop;
}

NetworkController nominal_network_on_rig(const ExperimentResult& learned,
                                         const RobustnessPoint& point) {
  ExperimentConfig nominal = robustness_config(learned.config, point);
  nominal.plant = learned.config.plant;
  return make_network_controller(nominal, learned.network);
}

NetworkController network_refined_on_rig(const ExperimentResult& learned,
                                         const RobustnessPoint& point, int index) {
  ExperimentConfig config = robustness_config(learned.config, point);
  config.net.refine_overshoot_per_cm = config.net.rig_refine_overshoot_per_cm;
  config.net.inputs = NetworkInputs::kObserver;
  const LearningSpace space(config.learn, config.plant.beam_length_m);
  Mlp net = with_controller_inputs(config, learned.network);
  const auto seed = static_cast<std::uint64_t>(learned.config.run.seed);
  const auto stream = static_cast<std::uint64_t>(index);
  if (config.net.rig_refine_refit_decay > 0.0) {
    net = refit_network(net, config.learn.action_limit_rad, config.net,
                        config.net.rig_refine_refit_decay,
                        derive_seed(seed, kRigRefitStream + stream));
  }
  refine_network(config, space, net, derive_seed(seed, kRigRefineStream + stream));
  return make_network_controller(config, std::move(net));
}

bool refines_on_each_rig(const ExperimentResult& learned) {
  return learned.config.net.refine_generations > 0 && learned.fit.iterations > 0;
}

std::vector<RobustnessRow> robustness_table(const ExperimentResult& learned,
                                            std::vector<RobustnessRun>* runs,
                                            const std::function<void(int, int)>& progress) {
  const bool refine = refines_on_each_rig(learned);
  std::vector<const char*> names{"tabular", "network", "pid_nominal", "lqr_nominal"};
  if (refine) {
    names.emplace_back("network_rig");
  }
  names.emplace_back("pid");
  names.emplace_back("lqr");
  std::vector<std::vector<double>> itae(names.size());
  std::vector<int> settled(names.size(), 0);
  const auto grid = robustness_grid();
  int index = 0;
  for (const RobustnessPoint& point : grid) {
    const ExperimentConfig config = robustness_config(learned.config, point);
    // The nominal plant at this rig's period: what a design that does not know the rig has.
    ExperimentConfig nominal = config;
    nominal.plant = learned.config.plant;
    const LearningSpace space(config.learn, config.plant.beam_length_m);
    TabularController tabular(space, learned.policy);
    NetworkController network = nominal_network_on_rig(learned, point);
    PidController pid_nominal = make_pid(nominal);
    LqrController lqr_nominal = make_lqr(nominal);
    std::vector<Controller*> controllers{&tabular, &network, &pid_nominal, &lqr_nominal};
    std::optional<NetworkController> network_rig;
    if (refine) {
      network_rig.emplace(network_refined_on_rig(learned, point, index));
      controllers.push_back(&*network_rig);
    }
    PidController pid = make_pid(config);
    LqrController lqr = make_lqr(config);
    controllers.push_back(&pid);
    controllers.push_back(&lqr);
    for (std::size_t k = 0; k < controllers.size(); ++k) {
      const ControllerEvaluation e =
          evaluate_controller(config, space, *controllers[k], names[k], config.eval.start_m);
      const bool met = meets_robustness_target(e, point.period_s);
      settled[k] += met ? 1 : 0;
      itae[k].push_back(e.tight_band.itae_m_s2 * kCmPerM);
      if (runs != nullptr) {
        runs->push_back({names[k], point, met, e.tight_band.settled, e.tight_band.settling_time_s,
                         e.reached_end_stop, e.tight_band.itae_m_s2 * kCmPerM});
      }
    }
    ++index;
    if (progress) {
      progress(index, static_cast<int>(grid.size()));
    }
  }
  std::vector<RobustnessRow> rows;
  rows.reserve(names.size());
  for (std::size_t k = 0; k < names.size(); ++k) {
    auto& values = itae[k];
    std::nth_element(values.begin(),
                     values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2), values.end());
    rows.push_back(
        {names[k], settled[k], static_cast<int>(grid.size()), values[values.size() / 2]});
  }
  return rows;
}

}  // namespace qbeam
