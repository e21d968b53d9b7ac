#pragma once
/// @file What the REST server asks of the daemon, in JSON and edge units. The server owns HTTP
/// (routing, limits, auth, errors, streams); a Backend owns the meaning of each request.

#include <chrono>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace qbeam::api {

class MetricsWriter;

/// A request the backend refuses: the HTTP status, a stable code, and a sentence naming what was
/// wrong (the field and the rule it broke).
class ApiError : public std::runtime_error {
 public:
  ApiError(int status, std::string code, const std::string& message)
      : std::runtime_error(message), status_(status), code_(std::move(code)) {}
  [[nodiscard]] int status() const { return status_; }
  [[nodiscard]] const std::string& code() const { return code_; }

 private:
  int status_;
  std::string code_;
};

/// One telemetry sample, already rendered as a JSON object.
struct TelemetryEvent {
  std::uint64_t sequence = 0;
  std::string json;
};

/// The daemon behind the routes. Every method may be called from several server threads at once
/// and must never delay a control period. Methods throw ApiError for requests they refuse.
class Backend {
 public:
  Backend() = default;
  Backend(const Backend&) = delete;
  Backend& operator=(const Backend&) = delete;
  Backend(Backend&&) = delete;
  Backend& operator=(Backend&&) = delete;
  virtual ~Backend() = default;

  /// A response body shared by the requests that read it until what it shows changes.
  using SharedBody = std::shared_ptr<const std::string>;

  virtual nlohmann::json status() = 0;
  /// GET /status and GET /q as the bytes served: by default rendered per request; a backend may
  /// render them once per change of what they show.
  virtual SharedBody status_body() { return std::make_shared<const std::string>(status().dump()); }
  virtual SharedBody q_body() { return std::make_shared<const std::string>(q().dump()); }
  /// A request that may have changed what the daemon shows has been answered: what a later
  /// status_body() serves reflects it.
  virtual void changed() {}
  /// {"ok": bool, "problems": [sentences]}: not ok while the rig's link is down, a fault is
  /// latched or the loop has stalled (GET /api/v1/health answers 503 then).
  virtual nlohmann::json health() = 0;
  virtual nlohmann::json config() = 0;
  virtual nlohmann::json patch_config(const nlohmann::json& changes) = 0;

  /// Starts a learning session; returns its id and parameters.
  virtual nlohmann::json start_trials(const nlohmann::json& request) = 0;
  virtual nlohmann::json stop_trials() = 0;
  /// The ball is where a person was asked to put it, or a paused placement is to be tried again;
  /// returns status.learning.
  virtual nlohmann::json continue_trial() = 0;
  virtual nlohmann::json trials(std::size_t offset, std::size_t limit) = 0;
  virtual nlohmann::json trial(const std::string& id) = 0;
  virtual std::string trial_csv(const std::string& id) = 0;

  virtual nlohmann::json q() = 0;
  virtual nlohmann::json put_q(const nlohmann::json& table) = 0;
  virtual nlohmann::json delete_q() = 0;
  virtual nlohmann::json policy() = 0;

  virtual nlohmann::json train_network() = 0;
  virtual nlohmann::json network() = 0;
  virtual nlohmann::json put_network(const nlohmann::json& network) = 0;

  /// Step responses of every available controller on the simulated plant (Fig. 9, Table 3).
  virtual nlohmann::json evaluate(const nlohmann::json& request) = 0;

  /// The rig's calibration (ADC → position, beam angle → servo) and where it came from.
  virtual nlohmann::json calibration() = 0;
  /// Validates, persists and applies a calibration.
  virtual nlohmann::json put_calibration(const nlohmann::json& calibration) = 0;

  /// Identification (docs/MODEL.md, "Identification"): starts an excitation in the loop, whose
  /// record is fitted once whole; its state, progress and newest result; a stop; the newest
  /// profile (what --plant-profile reads).
  virtual nlohmann::json start_identification(const nlohmann::json& request) = 0;
  virtual nlohmann::json identification() = 0;
  virtual nlohmann::json stop_identification() = 0;
  virtual nlohmann::json identification_profile() = 0;
  /// POST /api/v1/commissioning (202): the rig handed over to `qbeamd commission`.
  virtual nlohmann::json start_commissioning(const nlohmann::json& request) = 0;
  virtual nlohmann::json commissioning() = 0;
  virtual nlohmann::json stop_commissioning() = 0;

  virtual nlohmann::json set_mode(const nlohmann::json& request) = 0;
  virtual nlohmann::json estop() = 0;
  virtual nlohmann::json reset_fault() = 0;

  /// Samples with a sequence number above `after` (without it: the newest `limit`), oldest first,
  /// at most `limit`; waits up to `wait` for the first one when there is none yet.
  virtual std::vector<TelemetryEvent> telemetry(std::optional<std::uint64_t> after,
                                                std::size_t limit,
                                                std::chrono::milliseconds wait) = 0;
  /// Sequence number of the newest sample (0 with none yet).
  virtual std::uint64_t newest_sequence() = 0;

  /// The daemon's metric families, in the Prometheus text format.
  virtual void write_metrics(MetricsWriter& out) = 0;
};

}  // namespace qbeam::api
