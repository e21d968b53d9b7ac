#include "supervisor/supervisor.hpp"

#include "common/clock.hpp"
#include "common/log.hpp"
#include "common/text_format.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/core/policy.hpp"
#include "qbeam/core/units.hpp"

namespace qbeam::daemon {

Supervisor::Supervisor(LoopHandle& loop, const ServeConfig& config)
    : loop_(loop),
      fixed_(config),
      started_ns_(monotonic_ns()),
      config_(config),
      store_(config.state_dir, config.serve.state_reserve_bytes),
      log_(store_, config.serve.trial_logs_keep),
      refiner_(loop.space(), config.experiment.learn),
      sessions_(loop, log_, store_, network_, refiner_, config_, closing_),
      identifications_(loop, config_, calibration_, config.state_dir, closing_),
      commissioning_(config.state_dir, config.plant == PlantKind::kFirmata),
      housekeeping_(loop, history_, log_, sessions_, identifications_, refiner_, store_, config_) {}

bool Supervisor::load_saved_state() {
  store_.remove_temporaries();
  log_.load();
  auto saved = store_.load_q(loop_.space());
  if (!saved) {
    return false;
  }
  auto& [q, visits] = *saved;
  loop_.load_state(q, visits);
  if (auto network = store_.load_network(network_input_count(loop_.config()))) {
    install_tabular(loop_, extract_policy(loop_.space(), q, visits));
    install_network(loop_, *network);
    network_.set(*network, api::network_to_json(*network).dump());
    loaded_ = Loaded{q, visits, *network};
    return true;
  }
  if ((visits.array() > 0).any()) {
    const PolicyNetwork learned = install_learned(loop_, q, visits);
    network_.set(learned.network, api::network_to_json(learned.network).dump());
    log(kLogInfo, "policy installed; " + network_fit_text(learned));
    loaded_ = Loaded{q, visits, learned.network};
    return true;
  }
  return false;
}

Mode Supervisor::resume_mode() {
  if (!loaded_) {
    return config_.read([](const ServeConfig& c) { return c.serve.after_learning; });
  }
  const Mode mode = sessions_.gated_mode(loaded_->q, loaded_->visits, loaded_->network);
  loaded_.reset();
  return mode;
}

void Supervisor::shut_down() {
  closing_.store(true);
  history_.close();
}

}  // namespace qbeam::daemon
