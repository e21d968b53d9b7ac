#pragma once
/// @file The REST API's meaning: each route of api::Backend on the supervisor's parts and the
/// loop's handle, on the server's threads. Status JSON (status.cpp), metrics and telemetry
/// (metrics.cpp), the rest (backend.cpp). Nothing here waits on the loop except by polling its
/// published status.

#include <functional>

#include "api_backend/body_cache.hpp"
#include "api_backend/requests.hpp"
#include "qbeam/api/backend.hpp"
#include "qbeam/core/thread_safety.hpp"
#include "supervisor/supervisor.hpp"

namespace qbeam::daemon {

/// The longest a GET /status body is served after it was rendered: what the loop publishes is
/// keyed, the rest (the session log, the gate, the saving) at most this stale.
inline constexpr std::int64_t kStatusBodyMaxAge_ns = 20'000'000;

/// One controller's gate test as status and the upload answers show it.
nlohmann::json gate_test_json(const GateTest& test);

class ApiBackend final : public api::Backend {
 public:
  explicit ApiBackend(Supervisor& supervisor) : supervisor_(supervisor), loop_(supervisor.loop()) {}

  nlohmann::json status() override;
  SharedBody status_body() override;
  SharedBody q_body() override;
  void changed() override { status_cache_.invalidate(); }
  nlohmann::json health() override;
  nlohmann::json config() override;
  nlohmann::json patch_config(const nlohmann::json& changes) override;
  nlohmann::json start_trials(const nlohmann::json& request) override;
  nlohmann::json stop_trials() override;
  nlohmann::json continue_trial() override;
  nlohmann::json trials(std::size_t offset, std::size_t limit) override;
  nlohmann::json trial(const std::string& id) override;
  std::string trial_csv(const std::string& id) override;
  nlohmann::json q() override;
  nlohmann::json put_q(const nlohmann::json& table) override;
  nlohmann::json delete_q() override;
  nlohmann::json policy() override;
  nlohmann::json train_network() override;
  nlohmann::json network() override;
  nlohmann::json put_network(const nlohmann::json& document) override;
  nlohmann::json evaluate(const nlohmann::json& request) override;
  nlohmann::json start_identification(const nlohmann::json& request) override;
  nlohmann::json identification() override;
  nlohmann::json stop_identification() override;
  nlohmann::json identification_profile() override;
  nlohmann::json start_commissioning(const nlohmann::json& request) override;
  nlohmann::json commissioning() override;
  nlohmann::json stop_commissioning() override;
  nlohmann::json calibration() override;
  nlohmann::json put_calibration(const nlohmann::json& document) override;
  nlohmann::json set_mode(const nlohmann::json& request_body) override;
  nlohmann::json estop() override { return estop(Fault::kEstop); }
  /// Latches safe with `reason`: the e-stop's, or kModeSafe for PUT /mode safe.
  nlohmann::json estop(Fault reason);
  nlohmann::json reset_fault() override;
  std::vector<api::TelemetryEvent> telemetry(std::optional<std::uint64_t> after, std::size_t limit,
                                             std::chrono::milliseconds wait) override;
  std::uint64_t newest_sequence() override;
  void write_metrics(api::MetricsWriter& out) override;

 private:
  /// 503 shutting_down once the supervisor shuts down; 409 commissioning while the rig is handed
  /// over to one (every write but the e-stop and the commissioning's stop).
  void refuse_when_closing() const;
  /// Up to 30 s for a commissioning asked to stop to hand the rig back.
  void wait_until_handed_back() const;
  /// Posts a command (after shutdown only an e-stop); its ticket. 503 when the queue is full.
  std::uint64_t post(OwnedCommand command);
  /// 409 learning while a session runs, and 409 finishing while one that ended installs its
  /// results (refuse_while_finishing).
  void refuse_while_learning(const char* what) const;
  /// 409 finishing while a completed session's end is worked out: what it installs would replace
  /// an upload made meanwhile.
  void refuse_while_finishing(const char* what) const;
  /// 409 plant_not_ready naming why, when the plant cannot be controlled.
  void refuse_unless_plant_ready(const std::string& what) const;
  /// 409 identifying while an identification records or fits.
  void refuse_while_identifying(const std::string& what) const;
  struct QSnapshot {
    Eigen::MatrixXd q;
    Eigen::MatrixXi visits;
    std::uint64_t version = 0;
  };
  [[nodiscard]] QSnapshot q_snapshot() const;
  /// Polls until the loop publishes a Q newer than `version`; nothing on timeout.
  [[nodiscard]] std::optional<QSnapshot> wait_for_q_after(std::uint64_t version) const;
  [[nodiscard]] nlohmann::json start_session(const SessionRequest& request);
  [[nodiscard]] std::optional<std::string> trial_rows(const std::string& id) const;
  [[nodiscard]] nlohmann::json loop_json(const LoopStatus& st) const;
  [[nodiscard]] api::ApiError no_trial_log(const std::string& id) const;
  [[nodiscard]] nlohmann::json learning_json(const LoopStatus& st) const;
  /// The controller that `driving` (tabular or network) drives with was replaced by an upload or
  /// a training: with serve.gate on, `test` runs it on the plant model and its verdict takes the
  /// old one's place (answered, logged); with the gate off the old verdict is forgotten and null
  /// answered.
  nlohmann::json gate_replaced(Mode driving, const std::function<GateTest()>& test);

  Supervisor& supervisor_;
  LoopHandle& loop_;
  /// Keyed on the loop's status and latency versions; besides those the status shows the
  /// supervisor's (session, gate, saving, plant link), at most this old, or rendered again after
  /// any request that changes something.
  BodyCache status_cache_{kStatusBodyMaxAge_ns};
  BodyCache q_cache_;  ///< keyed on Q's version: nothing else in it changes
};

}  // namespace qbeam::daemon
