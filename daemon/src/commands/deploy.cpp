#include "commands/deploy.hpp"

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>

#include "commands/api_client.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/text_format.hpp"
#include "config/serve_config.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;

/// The document in `path` as text, checked to be JSON; nothing when the file is absent.
std::optional<std::string> read_document(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return std::nullopt;
  }
  std::string text;
  try {
    text = read_text_file(path);
  } catch (const std::exception& e) {
    throw UsageError{path.string() + ": " + e.what()};
  }
  if (!json::accept(text)) {
    throw UsageError{path.string() + ": not JSON (qbeamd experiment --out writes it)"};
  }
  return text;
}

/// "passed (settled from 6 of 6 starts)", from an upload's `gate` member.
std::string gate_line(const json& gate) {
  if (gate.is_null()) {
    return "gate off (serve.gate)";
  }
  std::string line = std::string(gate.value("passed", false) ? "passed" : "FAILED") +
                     " the gate on the daemon's plant model (settled from " +
                     std::to_string(gate.value("settled", 0)) + " of " +
                     std::to_string(gate.value("starts", 0)) + " starts";
  if (gate.value("end_stops", 0) > 0) {
    line += ", at an end stop from " + std::to_string(gate.value("end_stops", 0));
  }
  if (gate.contains("failed_starts_cm") && !gate.at("failed_starts_cm").empty()) {
    line += "; failed from";
    for (const auto& start : gate.at("failed_starts_cm")) {
      line += " " + fixed(start.get<double>(), 0);
    }
    line += " cm";
  }
  line += ")";
  if (gate.contains("fallback")) {
    line += "; it was driving, so " + gate.at("fallback").get<std::string>() + " holds the ball";
  }
  return line;
}

}  // namespace

int run_deploy_command(const DeployOptions& options, std::ostream& out) {
  if (options.mode != "network" && options.mode != "tabular" && options.mode != "none") {
    throw UsageError{"--mode: '" + options.mode + "' is not network, tabular or none"};
  }
  if (!(options.timeout_s > 0.0)) {
    throw UsageError{"--timeout-s: must be above 0"};
  }
  const std::filesystem::path dir(options.from_dir);
  const auto q = read_document(dir / "q.json");
  const auto network = read_document(dir / "network.json");
  if (!q && !network) {
    throw UsageError{dir.string() +
                     ": holds neither q.json nor network.json (qbeamd experiment --out DIR "
                     "writes both)"};
  }
  if ((options.mode == "tabular" && !q) || (options.mode == "network" && !network)) {
    throw UsageError{"--mode " + options.mode + ": " + dir.string() + " has no " +
                     (options.mode == "tabular" ? "q.json" : "network.json")};
  }
  ApiClient api(options.to_url, options.timeout_s, api_token(options.token_file));
  // The controller the mode would drive with failed the daemon's gate.
  const auto failed = [&](const json& answer, const char* controller) {
    return options.mode == controller && answer.contains("gate") && answer.at("gate").is_object() &&
           !answer.at("gate").value("passed", false);
  };
  bool failed_gate = false;
  if (q) {
    const json answer = api.put("q", *q);
    out << "q: " << answer.value("states", 0) << " states x " << answer.value("actions", 0)
        << " actions installed; tabular " << gate_line(answer.value("gate", json())) << "\n";
    failed_gate = failed_gate || failed(answer, "tabular");
  }
  if (network) {
    const json answer = api.put("network", *network);
    out << "network: " << answer.value("hidden", 0) << " hidden units installed; network "
        << gate_line(answer.value("gate", json())) << "\n";
    failed_gate = failed_gate || failed(answer, "network");
  }
  if (options.mode == "none") {
    out << "mode: unchanged (--mode none)\n";
    return 0;
  }
  if (failed_gate && !options.accept_failed_gate) {
    out << "mode: not switched to " << options.mode
        << ": it failed the gate (--accept-failed-gate drives with it anyway)";
    // An idle rig's ball lies at an end stop: the daemon's fallback, the one its gate hands the
    // ball to at a session's end, holds it instead.
    const std::string fallback =
        api.get("config").at("values").value("serve.gate_fallback", std::string("idle"));
    if (api.get("status").value("mode", std::string()) == "idle" && fallback != "idle") {
      const json answer = api.put("mode", json{{"mode", fallback}}.dump());
      out << "; the daemon's fallback (serve.gate_fallback) " << answer.value("mode", fallback)
          << " holds the ball instead";
    }
    out << "\n";
    return 1;
  }
  json request{{"mode", options.mode}};
  if (options.accept_failed_gate) {
    request["accept_failed_gate"] = true;
  }
  const json answer = api.put("mode", request.dump());
  out << "mode: " << answer.value("mode", options.mode) << "\n";
  return 0;
}

}  // namespace qbeam::daemon
