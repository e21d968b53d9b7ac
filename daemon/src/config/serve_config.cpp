#include "config/serve_config.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "common/error.hpp"
#include "common/text_format.hpp"
#include "qbeam/api/json_codec.hpp"
#include "qbeam/api/request_guard.hpp"
#include "qbeam/api/rest_server.hpp"

namespace qbeam::daemon {
namespace {

using nlohmann::json;

#define QBEAM_BIND_SERVE(...) QBEAM_PARAM_BIND(ServeParams, , "serve.", __VA_ARGS__)
#define QBEAM_BIND_AGENT(...) QBEAM_PARAM_BIND(ServeParams, , "agent.", __VA_ARGS__)
const std::vector<ParamBinding<ServeParams>> kServeBindings{
    QBEAM_SERVE_PARAMS(QBEAM_BIND_SERVE) QBEAM_AGENT_PARAMS(QBEAM_BIND_AGENT)};
const ParamTable<ServeParams> kServeTable{kServeBindings};

/// Sets `key` from text through whichever table declares it (serve.* or the experiment's).
std::optional<std::string> set_key(ServeConfig& config, const std::string& key,
                                   const std::string& text) {
  if (kServeTable.find(key) != nullptr) {
    return kServeTable.set(config.serve, key, text);
  }
  if (rig_params().find(key) != nullptr) {
    return rig_params().set(config.rig, key, text);
  }
  return experiment_params().set(config.experiment, key, text);
}

void set_from_json(ServeConfig& config, const std::string& key, const json& value) {
  if (auto error = set_config_key(config, key, value)) {
    throw UsageError{"config: " + *error};
  }
}

/// api.allowed_origins / api.allowed_hosts, or nullptr for any other key.
std::vector<std::string>* list_key(ServeConfig& config, const std::string& key) {
  if (key == "api.allowed_origins") {
    return &config.allowed_origins;
  }
  if (key == "api.allowed_hosts") {
    return &config.allowed_hosts;
  }
  return nullptr;
}

/// A list key from --set (or a string in the config file): comma-separated.
void set_list_text(std::vector<std::string>& list, const std::string& text) {
  list.clear();
  std::stringstream items(text);
  std::string item;
  while (std::getline(items, item, ',')) {
    if (!item.empty()) {
      list.push_back(item);
    }
  }
}

/// A list key from the config file: an array of strings (or one comma-separated string).
void set_list(std::vector<std::string>& list, const std::string& key, const json& value) {
  if (value.is_string()) {
    set_list_text(list, value.get<std::string>());
    return;
  }
  list.clear();
  if (!value.is_array()) {
    throw UsageError{"config: " + key + ": expected an array of strings"};
  }
  for (const auto& item : value) {
    if (!item.is_string()) {
      throw UsageError{"config: " + key + ": expected an array of strings"};
    }
    list.push_back(item.get<std::string>());
  }
}

void set_from_text(ServeConfig& config, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw UsageError{"--set '" + assignment + "' is not of the form key=value"};
  }
  const std::string key = assignment.substr(0, eq);
  const std::string value = assignment.substr(eq + 1);
  if (auto* list = list_key(config, key)) {
    set_list_text(*list, value);
    return;
  }
  if (auto error = set_key(config, key, value)) {
    throw UsageError{"--set " + *error};
  }
}

}  // namespace

const ParamTable<ServeParams>& serve_params() { return kServeTable; }

std::optional<std::string> set_config_key(ServeConfig& config, const std::string& key,
                                          const json& value) {
  // JSON's own types: a boolean key takes true or false, a number key a number, a named choice
  // a string ("yes" or 1 for a boolean is refused, as is "5" for a number).
  const ParamSpec* spec = nullptr;
  if (const auto* b = serve_params().find(key)) {
    spec = &b->spec;
  } else if (const auto* e = experiment_params().find(key)) {
    spec = &e->spec;
  } else if (const auto* r = rig_params().find(key)) {
    spec = &r->spec;
  }
  if (spec != nullptr) {
    const bool fits = spec->kind == ParamKind::kBoolean  ? value.is_boolean()
                      : spec->kind == ParamKind::kChoice ? value.is_string()
                                                         : value.is_number();
    if (!fits) {
      return key + ": " + value.dump() + " is not " +
             (spec->kind == ParamKind::kBoolean  ? "true or false"
              : spec->kind == ParamKind::kChoice ? "a string"
                                                 : "a number");
    }
  }
  std::string text;
  if (value.is_string()) {
    text = value.get<std::string>();
  } else if (value.is_boolean()) {
    text = value.get<bool>() ? "true" : "false";
  } else if (value.is_number()) {
    std::ostringstream out;
    out.precision(17);
    out << value.get<double>();
    text = out.str();
  } else {
    return key + ": expected a number, boolean or string";
  }
  return set_key(config, key, text);
}

std::span<const std::string_view> runtime_keys() {
  static constexpr std::array<std::string_view, 7> kRuntimeKeys{
      "learn.trials", "learn.max_iterations", "learn.settle_iterations", "serve.after_learning",
      "serve.gate",   "serve.gate_fallback",  "serve.history_samples"};
  return kRuntimeKeys;
}

namespace {

/// Every declared key's value, in its unit, as GET /config shows it.
json config_values(const ServeConfig& config) {
  json values = api::config_to_json(config.experiment);
  values.update(api::params_to_json(serve_params(), config.serve));
  return values;
}

}  // namespace

ConfigReload apply_runtime_keys(const ServeConfig& fresh, ServeConfig& running) {
  const json now = config_values(running);
  const json next = config_values(fresh);
  ConfigReload reload;
  const auto runtime = runtime_keys();
  for (const auto& [key, value] : next.items()) {
    if (now.contains(key) && now.at(key) == value) {
      continue;
    }
    if (std::find(runtime.begin(), runtime.end(), key) == runtime.end()) {
      reload.need_restart.push_back(key);
      continue;
    }
    if (auto error = set_config_key(running, key, value)) {
      reload.need_restart.push_back(key + " (" + *error + ")");
      continue;
    }
    reload.applied.push_back(key + "=" + value.dump());
  }
  return reload;
}

std::string api_token(const std::string& token_file) {
  if (const char* env = std::getenv("QBEAM_API_TOKEN"); env != nullptr && *env != '\0') {
    return env;
  }
  if (token_file.empty()) {
    return {};
  }
  std::ifstream in(token_file);
  if (!in) {
    throw UsageError{"api token file: cannot open '" + token_file + "'"};
  }
  std::string token;
  std::getline(in, token);
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back())) != 0) {
    token.pop_back();
  }
  if (token.empty()) {
    throw UsageError{"api token file: '" + token_file + "' holds no token"};
  }
  return token;
}

std::vector<std::string> plant_profile_assignments(const std::string& path) {
  const std::string where = "--plant-profile: " + path;
  std::ifstream in(path);
  if (!in) {
    throw UsageError{"--plant-profile: cannot open '" + path + "'"};
  }
  json profile;
  try {
    profile = json::parse(in);
  } catch (const json::parse_error& e) {
    throw UsageError{where + " is not JSON: " + e.what()};
  }
  return plant_profile_assignments(profile, where);
}

std::vector<std::string> plant_profile_assignments(const json& profile, const std::string& where) {
  if (!profile.is_object()) {
    throw UsageError{where + " must hold a JSON object of plant.* and sensor.* keys"};
  }
  const auto not_a_model_key = [&where](const std::string& key) {
    return UsageError{where + ": '" + key +
                      "' is not a plant.* or sensor.* key (see 'qbeamd params')"};
  };
  const auto not_a_number = [&where](const std::string& key, const json& value) {
    return UsageError{where + ": " + key + ": expected a number, got " + value.dump()};
  };
  std::vector<std::string> out;
  for (const auto& [key, value] : profile.items()) {
    if ((key.rfind("plant.", 0) != 0 && key.rfind("sensor.", 0) != 0) ||
        experiment_params().find(key) == nullptr) {
      throw not_a_model_key(key);
    }
    if (!value.is_number()) {
      throw not_a_number(key, value);
    }
    std::string assignment = key;
    assignment += '=';
    assignment += value.dump();
    out.push_back(std::move(assignment));
  }
  return out;
}

ServeConfig build_serve_config(const ServeOptions& options) {
  json file = json::object();
  if (!options.config_file.empty()) {
    std::ifstream in(options.config_file);
    if (!in) {
      throw UsageError{"--config: cannot open '" + options.config_file + "'"};
    }
    // A key given twice would silently take its last value: refused, naming it.
    std::vector<std::set<std::string>> seen;
    std::string duplicate;
    const json::parser_callback_t no_duplicates = [&](int /*depth*/, json::parse_event_t event,
                                                      json& parsed) {
      if (event == json::parse_event_t::object_start) {
        seen.emplace_back();
      } else if (event == json::parse_event_t::object_end && !seen.empty()) {
        seen.pop_back();
      } else if (event == json::parse_event_t::key && !seen.empty() &&
                 !seen.back().insert(parsed.get<std::string>()).second && duplicate.empty()) {
        duplicate = parsed.get<std::string>();
      }
      return true;
    };
    try {
      file = json::parse(in, no_duplicates);
    } catch (const json::parse_error& e) {
      throw UsageError{"--config: " + options.config_file + " is not JSON: " + e.what()};
    }
    if (!duplicate.empty()) {
      throw UsageError{"--config: " + options.config_file + ": key '" + duplicate +
                       "' is given twice"};
    }
    if (!file.is_object()) {
      throw UsageError{"--config: " + options.config_file + " must hold a JSON object"};
    }
  }
  return build_serve_config(file, options);
}

std::filesystem::path commissioned_file(const std::string& state_dir) {
  return std::filesystem::path(state_dir) / "commissioning" / "serve.json";
}

std::optional<Commissioned> load_commissioned(const std::string& state_dir) {
  const std::filesystem::path path = commissioned_file(state_dir);
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return std::nullopt;
  }
  const std::string where = "commissioned rig: " + path.string();
  std::ifstream in(path);
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::parse_error& e) {
    throw UsageError{where + " is not JSON: " + e.what() + " (qbeamd commission writes it)"};
  }
  if (!doc.is_object() || !doc.contains("preset") || !doc.at("preset").is_string() ||
      !doc.contains("profile")) {
    throw UsageError{where + R"(: expected {"preset": NAME, "profile": {plant.* keys}})"};
  }
  Commissioned out;
  out.file = path.string();
  out.preset = doc.at("preset").get<std::string>();
  out.profile = plant_profile_assignments(doc.at("profile"), where + ": profile");
  if (doc.contains("mode")) {
    const json& mode = doc.at("mode");
    if (!mode.is_string() || (mode != "tabular" && mode != "network")) {
      throw UsageError{where + R"(: mode: expected "tabular" or "network")"};
    }
    out.mode = mode.get<std::string>();
  }
  if (doc.contains("seed")) {
    if (!doc.at("seed").is_number_integer()) {
      throw UsageError{where + ": seed: expected an integer"};
    }
    out.seed = doc.at("seed").get<std::int64_t>();
  }
  return out;
}

namespace {

/// A string member of the config file, or `fallback`.
std::string file_string(const json& file, const char* key, const std::string& fallback) {
  const auto found = file.find(key);
  return found != file.end() && found->is_string() ? found->get<std::string>() : fallback;
}

/// The rig that `qbeamd commission` commissioned in the state directory the daemon will have,
/// when it will drive the rig (plant firmata); nothing otherwise.
std::optional<Commissioned> commissioned_rig(const json& file, const ServeOptions& options) {
  if (options.plant.value_or(file_string(file, "plant", "sim")) != "firmata") {
    return std::nullopt;
  }
  const char* env_state = std::getenv("STATE_DIRECTORY");
  const std::string state_dir = options.state_dir.value_or(
      file_string(file, "state_dir", env_state != nullptr ? std::string(env_state) : "state"));
  return load_commissioned(state_dir.empty() ? std::string("state") : state_dir);
}

/// The commissioned rig's profile, seed and verified controller, over the file's keys.
void apply_commissioned(const Commissioned& commissioned, ServeConfig& config) {
  for (const auto& assignment : commissioned.profile) {
    set_from_text(config, assignment);
  }
  if (commissioned.seed) {
    set_from_text(config, "seed=" + std::to_string(*commissioned.seed));
  }
  if (commissioned.mode) {
    set_from_text(config, "serve.after_learning=" + *commissioned.mode);
  }
  config.commissioned = commissioned.file;
}

/// A rig with no model of its own (neither a profile nor a commissioning) gets the LQR that
/// holds any rig of a bench rig's range; the file's and the command line's lqr.* keys, applied
/// after it, still win.
void apply_unidentified_rig(const json& file, const ServeOptions& options, bool commissioned,
                            ServeConfig& config) {
  if (options.plant.value_or(file_string(file, "plant", "sim")) == "firmata" &&
      !options.plant_profile && !commissioned) {
    apply_unidentified_rig_lqr(config.experiment);
    config.unidentified_rig = true;
  }
}

/// agent.fallback one of the modes that can hold a ball; the agent socket's path defaulted and
/// short enough to bind.
void check_agent_settings(ServeConfig& config) {
  if (const Mode f = config.serve.agent_fallback;
      f != Mode::kLqr && f != Mode::kPid && f != Mode::kIdle) {
    throw UsageError{"agent.fallback: '" + std::string(mode_name(f)) +
                     "' is not one of lqr, pid, idle"};
  }
  if (config.agent_socket.empty()) {
    config.agent_socket = (std::filesystem::path(config.state_dir) / "agent.sock").string();
    if (config.agent_socket.size() > kAgentSocketPathMax) {
      // The default under a deep state directory: serve without the socket rather than not at all.
      config.agent_socket_unavailable =
          "the agent socket's default path, " + config.agent_socket + ", is longer than " +
          std::to_string(kAgentSocketPathMax) +
          " bytes, the most a Unix socket's path may be: no agent can connect (set "
          "\"agent_socket\" in the config file to a shorter path)";
      config.agent_socket = "off";
    }
  }
  if (config.agent_socket != "off" && config.agent_socket.size() > kAgentSocketPathMax) {
    throw UsageError{"agent_socket: '" + config.agent_socket + "' is longer than " +
                     std::to_string(kAgentSocketPathMax) +
                     " bytes, the most a Unix socket's path may be; name a shorter one (or "
                     "\"off\")"};
  }
}

}  // namespace

ServeConfig build_serve_config(const json& file, const ServeOptions& options) {
  if (!file.is_object()) {
    throw UsageError{"config: must be a JSON object"};
  }
  if (file.contains("preset") && !file.at("preset").is_string()) {
    throw UsageError{"config: preset: expected a string"};
  }
  ServeConfig config;
  std::string token_file;
  std::string plant = "sim";
  // A commissioned rig: its preset and profile, unless the options or the file name others.
  const std::optional<Commissioned> commissioned = commissioned_rig(file, options);
  const auto named = file.find("preset");
  std::string preset = options.preset.value_or(
      named != file.end() ? named->get<std::string>()
                          : (commissioned ? commissioned->preset : std::string("paper")));
  if (auto error = apply_preset(config.experiment, preset)) {
    throw UsageError{"preset: " + *error};
  }
  config.preset = preset;
  apply_unidentified_rig(file, options, commissioned.has_value(), config);
  // The daemon's job is a learned controller that holds the ball: it learns in rounds until one
  // passes the gate. `qbeamd experiment` keeps the paper's single session (learn.until=trials).
  config.experiment.learn.until = LearnUntil::kGate;
  for (const auto& [key, value] : file.items()) {
    if (key == "preset") {
      continue;
    }
    if (key == "state_dir" || key == "http" || key == "api_token_file" || key == "web_dir" ||
        key == "plant" || key == "serial" || key == "agent_socket") {
      if (!value.is_string()) {
        throw UsageError{"config: " + key + ": expected a string"};
      }
      const std::string text = value.get<std::string>();
      (key == "state_dir"      ? config.state_dir
       : key == "http"         ? config.http
       : key == "web_dir"      ? config.web_dir
       : key == "plant"        ? plant
       : key == "serial"       ? config.serial
       : key == "agent_socket" ? config.agent_socket
                               : token_file) = text;
      continue;
    }
    if (auto* list = list_key(config, key)) {
      set_list(*list, key, value);
      continue;
    }
    if (kServeTable.find(key) == nullptr && rig_params().find(key) == nullptr &&
        experiment_params().find(key) == nullptr) {
      throw UsageError{"config: unknown key '" + key + "'"};
    }
    set_from_json(config, key, value);
  }
  if (options.plant_profile) {
    for (const auto& assignment : plant_profile_assignments(*options.plant_profile)) {
      set_from_text(config, assignment);
    }
  } else if (commissioned) {
    apply_commissioned(*commissioned, config);
  }
  for (const auto& assignment : options.assignments) {
    set_from_text(config, assignment);
  }
  if (options.sim_speed) {
    set_from_text(config, "serve.sim_speed=" + std::to_string(*options.sim_speed));
  }
  if (options.state_dir) {
    config.state_dir = *options.state_dir;
  }
  if (config.state_dir.empty()) {
    const char* env = std::getenv("STATE_DIRECTORY");
    config.state_dir = env != nullptr ? std::string(env) : std::string("state");
  }
  fit_actions_to_plant(config.experiment);
  if (auto error = validate(config.experiment)) {
    throw UsageError{*error};
  }
  plant = options.plant.value_or(plant);
  config.serial = options.serial.value_or(config.serial);
  const auto* const kind = std::find(kPlantKindNames.begin(), kPlantKindNames.end(), plant);
  if (kind == kPlantKindNames.end()) {
    throw UsageError{"plant: '" + plant + "' is not one of " + comma_list(kPlantKindNames)};
  }
  config.plant = static_cast<PlantKind>(kind - kPlantKindNames.begin());
  if (config.plant == PlantKind::kFirmata && config.serial.empty()) {
    throw UsageError{"plant firmata needs the rig's port: --serial /dev/ttyACM0 (or \"serial\")"};
  }
  if (config.plant == PlantKind::kFirmata && config.serve.sim_speed != 1.0) {
    throw UsageError{
        "serve.sim_speed: the rig runs in real time; only the simulated plant runs at " +
        fixed(config.serve.sim_speed, 1) + "x"};
  }
  check_agent_settings(config);
  if (config.rig.reconnect_max_s < config.rig.reconnect_min_s) {
    throw UsageError{"rig.reconnect_max_s must not be below rig.reconnect_min_s"};
  }
  config.http = options.http.value_or(config.http);
  config.web_dir = options.web_dir.value_or(config.web_dir);
  token_file = options.token_file.value_or(token_file);
  if (config.http != "off" && !parse_listen_address(config.http)) {
    throw UsageError{"http: '" + config.http +
                     "' is not ADDRESS:PORT (e.g. 127.0.0.1:8080) or off"};
  }
  try {
    (void)api::RequestGuard(config.allowed_origins, config.allowed_hosts);
  } catch (const std::invalid_argument& e) {
    throw UsageError{std::string("config: ") + e.what()};
  }
  config.token = api_token(token_file);
  if (config.http != "off" && config.token.empty() &&
      !api::is_loopback(parse_listen_address(config.http)->first)) {
    throw UsageError{"http: serving the API on " + config.http +
                     " needs a token (api_token_file, --token-file or QBEAM_API_TOKEN), or bind "
                     "to 127.0.0.1"};
  }
  return config;
}

std::optional<std::pair<std::string, int>> parse_listen_address(const std::string& text) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == text.size()) {
    return std::nullopt;
  }
  std::string host = text.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  int port = 0;
  const std::string digits = text.substr(colon + 1);
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), port);
  if (ec != std::errc{} || end != digits.data() + digits.size() || port < 0 || port > 65535) {
    return std::nullopt;
  }
  return std::make_pair(host, port);
}

}  // namespace qbeam::daemon
