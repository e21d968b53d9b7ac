#include "qbeam/api/rest_server.hpp"

#include <arpa/inet.h>
#include <httplib.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <random>
#include <regex>
#include <string_view>
#include <unordered_map>

#include "connection_pool.hpp"
#include "qbeam/api/metrics_writer.hpp"
#include "qbeam/api/request_guard.hpp"

namespace qbeam::api {
namespace {

using nlohmann::json;
using Handler = std::function<void(const httplib::Request&, httplib::Response&)>;

constexpr std::string_view kJson = "application/json";

void send_json(httplib::Response& res, int status, const json& body) {
  res.status = status;
  res.set_content(body.dump(), std::string(kJson));
}

void send_error(httplib::Response& res, int status, std::string_view code,
                std::string_view message) {
  send_json(res, status, json{{"error", {{"code", code}, {"message", message}}}});
}

/// The status codes counted in qbeam_http_requests_total; anything else counts as "other".
constexpr std::array<int, 18> kCountedStatuses{200, 201, 202, 204, 206, 304, 400, 401, 403,
                                               404, 405, 409, 411, 413, 415, 416, 500, 503};

constexpr std::string_view kCorsMethods = "GET, POST, PUT, PATCH, DELETE";
constexpr std::string_view kCorsHeaders = "Content-Type, Authorization, Last-Event-ID";

/// Parses a query parameter as a whole number in [lo, hi]; throws ApiError 400 naming it.
std::uint64_t query_number(const httplib::Request& req, const std::string& name,
                           std::uint64_t fallback, std::uint64_t lo, std::uint64_t hi) {
  if (!req.has_param(name)) {
    return fallback;
  }
  const std::string text = req.get_param_value(name);
  std::uint64_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc{} || end != text.data() + text.size() || value < lo || value > hi) {
    throw ApiError(400, "invalid_parameter",
                   name + ": expected a whole number from " + std::to_string(lo) + " to " +
                       std::to_string(hi));
  }
  return value;
}

bool constant_time_equal(std::string_view a, std::string_view b) {
  unsigned diff = a.size() == b.size() ? 0U : 1U;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned>(a[i] ^ (i < b.size() ? b[i] : 0));
  }
  return diff == 0U;
}

struct Route {
  const char* method;
  const char* path;  ///< OpenAPI template
  bool json_body;    ///< the request body, when present, must be JSON
};

// Every route of version 1; the OpenAPI document lists the same (a test holds them equal).
constexpr std::array<Route, 34> kRoutes{{
    {"get", "/api/v1/status", false},
    {"get", "/api/v1/health", false},
    {"get", "/api/v1/config", false},
    {"patch", "/api/v1/config", true},
    {"get", "/api/v1/trials", false},
    {"post", "/api/v1/trials", true},
    {"post", "/api/v1/trials/stop", false},
    {"post", "/api/v1/trials/continue", false},
    {"get", "/api/v1/trials/{id}", false},
    {"get", "/api/v1/q", false},
    {"put", "/api/v1/q", true},
    {"delete", "/api/v1/q", false},
    {"get", "/api/v1/policy", false},
    {"post", "/api/v1/network/train", false},
    {"get", "/api/v1/network", false},
    {"put", "/api/v1/network", true},
    {"post", "/api/v1/evaluate", true},
    {"get", "/api/v1/calibration", false},
    {"put", "/api/v1/calibration", true},
    {"get", "/api/v1/identification", false},
    {"post", "/api/v1/identification", true},
    {"post", "/api/v1/identification/stop", false},
    {"get", "/api/v1/identification/profile", false},
    {"get", "/api/v1/commissioning", false},
    {"post", "/api/v1/commissioning", true},
    {"post", "/api/v1/commissioning/stop", false},
    {"put", "/api/v1/mode", true},
    {"post", "/api/v1/estop", false},
    {"post", "/api/v1/fault/reset", false},
    {"get", "/api/v1/telemetry", false},
    {"get", "/api/v1/telemetry/stream", false},
    {"get", "/api/v1/openapi.json", false},
    {"get", "/metrics", false},
    {"get", "/", false},
}};

/// The route's path as a regex: {id} matches one path segment of safe characters.
std::string path_regex(std::string_view path) {
  std::string out;
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (path[i] == '{') {
      i = path.find('}', i);
      out += "([A-Za-z0-9_-]{1,64})";
    } else if (path[i] == '.') {
      out += "\\.";
    } else {
      out += path[i];
    }
  }
  return out;
}

std::string lower(std::string text) {
  for (auto& c : text) {
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  return text;
}

std::string upper(std::string text) {
  for (auto& c : text) {
    c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  }
  return text;
}

constexpr std::string_view kNoDashboard =
    "<!doctype html><html><head><meta charset=\"utf-8\"><title>qbeamd</title></head><body>"
    "<h1>qbeamd</h1><p>The dashboard is not installed here. The API is at "
    "<a href=\"/api/v1/status\">/api/v1/status</a>; its description at "
    "<a href=\"/api/v1/openapi.json\">/api/v1/openapi.json</a>.</p></body></html>";

}  // namespace

extern const char* const kOpenApiDocument;

namespace {

/// This server's run: 16 hex digits, new at every start. Event ids are `<sequence>@<run>`, so a
/// client that resumes with the id of an earlier run is told so instead of waiting for a
/// sequence number this run has not reached.
std::string new_run_id() {
  std::random_device entropy;
  const std::uint64_t run =
      (static_cast<std::uint64_t>(entropy()) << 32U) ^ static_cast<std::uint64_t>(entropy());
  std::array<char, 17> text{};
  std::snprintf(text.data(), text.size(), "%016llx", static_cast<unsigned long long>(run));
  return text.data();
}

}  // namespace

struct RestServer::Impl {
  Impl(Backend& b, RestOptions o)
      : backend(b), options(std::move(o)), guard(options.allowed_origins, options.allowed_hosts) {}

  Backend& backend;
  RestOptions options;
  RequestGuard guard;
  httplib::Server server;
  std::atomic<bool> stopping{false};
  std::atomic<int> streams{0};
  const std::string run_id = new_run_id();
  std::array<std::atomic<std::uint64_t>, kCountedStatuses.size() + 1> requests{};
  std::vector<std::regex> route_regex;
  std::array<Handler, kRoutes.size()> handlers;  ///< by route, for requests without a body
  /// GET routes without a parameter, by path: answered from pre_route without httplib's
  /// per-request look for a static file and its regex match over every route.
  std::unordered_map<std::string, std::size_t> exact_gets;

  void count(int status) {
    std::size_t i = 0;
    while (i < kCountedStatuses.size() && kCountedStatuses[i] != status) {
      ++i;
    }
    requests[i].fetch_add(1, std::memory_order_relaxed);
  }

  /// Guards: chunked or oversized bodies and, for mutating requests, the token — all before the
  /// body is read. A mutating request with neither Content-Length nor Transfer-Encoding has an
  /// empty body (RFC 9112 §6.3): it is answered here at once. httplib 0.11 would instead read
  /// "until the connection closes", which with curl -X POST (no -d) took the 5 s read timeout and
  /// ended in 400 — an e-stop that did not stop.
  httplib::Server::HandlerResponse pre_route(const httplib::Request& req, httplib::Response& res) {
    // First, for every request (static files and the stream included): a Host that is not
    // this daemon's, or a change sent by a page elsewhere.
    const RequestHeaders headers{req.method, req.get_header_value("Host"),
                                 req.get_header_value("X-Forwarded-Host"),
                                 req.get_header_value("Origin"), req.get_header_value("Referer")};
    if (const auto refusal = guard.check(headers)) {
      send_error(res, refusal->status, refusal->code, refusal->message);
      return httplib::Server::HandlerResponse::Handled;
    }
    if (const auto grant = guard.granted(headers.origin)) {
      res.set_header("Access-Control-Allow-Origin", *grant);
      res.set_header("Vary", "Origin");
      if (req.method == "OPTIONS") {  // a preflight from a configured origin
        res.set_header("Access-Control-Allow-Methods", std::string(kCorsMethods));
        res.set_header("Access-Control-Allow-Headers", std::string(kCorsHeaders));
        res.set_header("Access-Control-Max-Age", "600");
        res.status = 204;
        return httplib::Server::HandlerResponse::Handled;
      }
    }
    if (!is_mutating(req.method)) {
      if (req.method == "GET") {
        if (const auto hit = exact_gets.find(req.path); hit != exact_gets.end()) {
          handlers[hit->second](req, res);
          return httplib::Server::HandlerResponse::Handled;
        }
      }
      return httplib::Server::HandlerResponse::Unhandled;
    }
    if (lower(req.get_header_value("Transfer-Encoding")).find("chunked") != std::string::npos) {
      send_error(res, 411, "length_required",
                 "request bodies must have a Content-Length; chunked bodies are refused");
      return httplib::Server::HandlerResponse::Handled;
    }
    const std::string length = req.get_header_value("Content-Length");
    std::uint64_t bytes = 0;
    if (!length.empty()) {
      const auto [end, ec] = std::from_chars(length.data(), length.data() + length.size(), bytes);
      if (ec != std::errc{} || end != length.data() + length.size()) {
        send_error(res, 400, "invalid_header", "Content-Length is not a number");
        return httplib::Server::HandlerResponse::Handled;
      }
    }
    if (bytes > options.body_limit_bytes) {
      send_error(res, 413, "body_too_large",
                 "the body is " + std::to_string(bytes) + " bytes; the limit is " +
                     std::to_string(options.body_limit_bytes));
      res.set_header("Connection", "close");
      return httplib::Server::HandlerResponse::Handled;
    }
    // A stop only makes the rig safer: POST /estop is taken from anyone who may reach the API,
    // with the token, a wrong one or none. Every other write (the fault's reset included) needs
    // it.
    const bool estop = req.method == "POST" && req.path == "/api/v1/estop";
    if (!options.token.empty() && !estop) {
      const std::string auth = req.get_header_value("Authorization");
      constexpr std::string_view kBearer = "Bearer ";
      if (auth.empty()) {
        res.set_header("WWW-Authenticate", "Bearer");
        send_error(res, 401, "unauthorized", "this request needs 'Authorization: Bearer <token>'");
        return httplib::Server::HandlerResponse::Handled;
      }
      if (auth.rfind(kBearer, 0) != 0 ||
          !constant_time_equal(std::string_view(auth).substr(kBearer.size()), options.token)) {
        send_error(res, 403, "forbidden", "the bearer token is not the daemon's");
        return httplib::Server::HandlerResponse::Handled;
      }
    }
    if (length.empty() && !req.has_header("Transfer-Encoding")) {
      dispatch_bodyless(req, res);
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  }

  /// Runs the route's handler for a request without a body; no route: 404 or 405, as httplib's.
  void dispatch_bodyless(const httplib::Request& req, httplib::Response& res) {
    for (std::size_t i = 0; i < kRoutes.size(); ++i) {
      if (upper(kRoutes[i].method) == req.method && std::regex_match(req.path, route_regex[i])) {
        handlers[i](req, res);
        return;
      }
    }
    res.status = 404;
    on_error(req, res);
  }

  /// Bodies for what httplib answers itself (no route, too large, bad request): the same JSON
  /// error form; a path that exists under another method is 405 with Allow.
  httplib::Server::HandlerResponse on_error(const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) {
      return httplib::Server::HandlerResponse::Unhandled;
    }
    if (res.status == 404) {
      std::string allow;
      for (std::size_t i = 0; i < kRoutes.size(); ++i) {
        if (std::regex_match(req.path, route_regex[i])) {
          allow += (allow.empty() ? "" : ", ") + upper(kRoutes[i].method);
        }
      }
      if (!allow.empty()) {
        res.set_header("Allow", allow);
        send_error(res, 405, "method_not_allowed", "this path allows " + allow);
      } else {
        send_error(res, 404, "not_found", "no such resource");
      }
    } else if (res.status == 413) {
      send_error(
          res, 413, "body_too_large",
          "the body is over the limit of " + std::to_string(options.body_limit_bytes) + " bytes");
    } else {
      send_error(res, res.status, "http_error", "HTTP error " + std::to_string(res.status));
    }
    return httplib::Server::HandlerResponse::Handled;
  }

  /// Runs a handler with the error mapping every route shares.
  Handler wrap(
      const Route& route,
      std::function<void(const httplib::Request&, httplib::Response&, const json&)> handler) {
    return [this, route, handler = std::move(handler)](const httplib::Request& req,
                                                       httplib::Response& res) {
      try {
        json body = json::object();
        // POST bodies are optional (absent fields take defaults); PUT and PATCH need one.
        const bool optional = std::string_view(route.method) == "post";
        if (route.json_body && req.body.empty() && !optional) {
          throw ApiError(400, "body_required", "this request needs a JSON body");
        }
        if (route.json_body && !req.body.empty()) {
          const std::string type = lower(req.get_header_value("Content-Type"));
          if (type.rfind(kJson, 0) != 0) {
            throw ApiError(415, "unsupported_media_type",
                           "the body must be sent as Content-Type: application/json");
          }
          body = parse_json_body(req.body, options.max_json_depth);
        }
        handler(req, res, body);
      } catch (const ApiError& e) {
        send_error(res, e.status(), e.code(), e.what());
      } catch (const json::exception& e) {
        send_error(res, 400, "invalid_request", e.what());
      } catch (const std::exception& e) {
        send_error(res, 500, "internal", e.what());
      }
      // Answered or refused, what it changed shows in the next GET /status.
      if (is_mutating(req.method)) {
        backend.changed();
      }
    };
  }

  void add(const Route& route,
           std::function<void(const httplib::Request&, httplib::Response&, const json&)> handler) {
    const std::string pattern = path_regex(route.path);
    const std::string_view method = route.method;
    Handler h = wrap(route, std::move(handler));
    handlers[static_cast<std::size_t>(&route - kRoutes.data())] = h;
    if (method == "get") {
      server.Get(pattern, h);
    } else if (method == "post") {
      server.Post(pattern, h);
    } else if (method == "put") {
      server.Put(pattern, h);
    } else if (method == "patch") {
      server.Patch(pattern, h);
    } else {
      server.Delete(pattern, h);
    }
  }

  /// The handler of each route, by method and path.
  void install_routes();
  void stream(const httplib::Request& req, httplib::Response& res);
  void metrics(httplib::Response& res);
};

void RestServer::Impl::install_routes() {
  using Req = const httplib::Request&;
  using Res = httplib::Response&;
  using Body = const json&;
  auto route = [](std::string_view method, std::string_view path) -> const Route& {
    for (const auto& r : kRoutes) {
      if (method == r.method && path == r.path) {
        return r;
      }
    }
    throw std::logic_error("no route " + std::string(path));
  };
  auto ok = [](Res res, const json& body) { send_json(res, 200, body); };
  auto bytes = [](Res res, const Backend::SharedBody& body) {
    res.status = 200;
    res.set_content(*body, std::string(kJson));
  };
  add(route("get", "/api/v1/status"),
      [&](Req, Res res, Body) { bytes(res, backend.status_body()); });
  add(route("get", "/api/v1/health"), [&](Req, Res res, Body) {
    // 200 while the daemon can do its job, 503 with the reasons otherwise: for a monitor.
    const json health = backend.health();
    send_json(res, health.at("ok").get<bool>() ? 200 : 503, health);
  });
  add(route("get", "/api/v1/config"), [&](Req, Res res, Body) { ok(res, backend.config()); });
  add(route("patch", "/api/v1/config"),
      [&](Req, Res res, Body body) { ok(res, backend.patch_config(body)); });
  add(route("get", "/api/v1/trials"), [&](Req req, Res res, Body) {
    const auto offset = query_number(req, "offset", 0, 0, UINT32_MAX);
    const auto limit = query_number(req, "limit", 100, 1, 1000);
    ok(res, backend.trials(offset, limit));
  });
  add(route("post", "/api/v1/trials"),
      [&](Req, Res res, Body body) { send_json(res, 202, backend.start_trials(body)); });
  add(route("post", "/api/v1/trials/stop"),
      [&](Req, Res res, Body) { ok(res, backend.stop_trials()); });
  add(route("post", "/api/v1/trials/continue"),
      [&](Req, Res res, Body) { ok(res, backend.continue_trial()); });
  add(route("get", "/api/v1/trials/{id}"), [&](Req req, Res res, Body) {
    const std::string id = req.matches[1];
    if (req.get_header_value("Accept").find("text/csv") != std::string::npos) {
      res.set_content(backend.trial_csv(id), "text/csv");
    } else {
      ok(res, backend.trial(id));
    }
  });
  add(route("get", "/api/v1/q"), [&](Req, Res res, Body) { bytes(res, backend.q_body()); });
  add(route("put", "/api/v1/q"), [&](Req, Res res, Body body) { ok(res, backend.put_q(body)); });
  add(route("delete", "/api/v1/q"), [&](Req, Res res, Body) { ok(res, backend.delete_q()); });
  add(route("get", "/api/v1/policy"), [&](Req, Res res, Body) { ok(res, backend.policy()); });
  add(route("post", "/api/v1/network/train"),
      [&](Req, Res res, Body) { ok(res, backend.train_network()); });
  add(route("get", "/api/v1/network"), [&](Req, Res res, Body) { ok(res, backend.network()); });
  add(route("put", "/api/v1/network"),
      [&](Req, Res res, Body body) { ok(res, backend.put_network(body)); });
  add(route("post", "/api/v1/evaluate"),
      [&](Req, Res res, Body body) { ok(res, backend.evaluate(body)); });
  add(route("get", "/api/v1/calibration"),
      [&](Req, Res res, Body) { ok(res, backend.calibration()); });
  add(route("put", "/api/v1/calibration"),
      [&](Req, Res res, Body body) { ok(res, backend.put_calibration(body)); });
  add(route("get", "/api/v1/identification"),
      [&](Req, Res res, Body) { ok(res, backend.identification()); });
  add(route("post", "/api/v1/identification"),
      [&](Req, Res res, Body body) { send_json(res, 202, backend.start_identification(body)); });
  add(route("post", "/api/v1/identification/stop"),
      [&](Req, Res res, Body) { ok(res, backend.stop_identification()); });
  add(route("get", "/api/v1/identification/profile"), [&](Req, Res res, Body) {
    res.set_header("Content-Disposition", "attachment; filename=\"profile.json\"");
    ok(res, backend.identification_profile());
  });
  add(route("get", "/api/v1/commissioning"),
      [&](Req, Res res, Body) { ok(res, backend.commissioning()); });
  add(route("post", "/api/v1/commissioning"),
      [&](Req, Res res, Body body) { send_json(res, 202, backend.start_commissioning(body)); });
  add(route("post", "/api/v1/commissioning/stop"),
      [&](Req, Res res, Body) { ok(res, backend.stop_commissioning()); });
  add(route("put", "/api/v1/mode"),
      [&](Req, Res res, Body body) { ok(res, backend.set_mode(body)); });
  add(route("post", "/api/v1/estop"), [&](Req, Res res, Body) { ok(res, backend.estop()); });
  add(route("post", "/api/v1/fault/reset"),
      [&](Req, Res res, Body) { ok(res, backend.reset_fault()); });
  add(route("get", "/api/v1/telemetry"), [&](Req req, Res res, Body) {
    const auto limit = query_number(req, "limit", 1000, 1, 10000);
    std::optional<std::uint64_t> after;
    if (req.has_param("since")) {
      after = query_number(req, "since", 0, 0, UINT64_MAX);
    }
    const auto events = backend.telemetry(after, limit, std::chrono::milliseconds(0));
    std::string out = "{\"samples\":[";
    for (std::size_t i = 0; i < events.size(); ++i) {
      out += (i == 0 ? "" : ",") + events[i].json;
    }
    out += "],\"newest\":" + std::to_string(backend.newest_sequence()) + "}";
    res.set_content(out, std::string(kJson));
  });
  add(route("get", "/api/v1/telemetry/stream"), [&](Req req, Res res, Body) { stream(req, res); });
  add(route("get", "/api/v1/openapi.json"),
      [](Req, Res res, Body) { res.set_content(kOpenApiDocument, std::string(kJson)); });
  add(route("get", "/metrics"), [&](Req, Res res, Body) { metrics(res); });
  const bool have_web = !options.web_dir.empty() && std::filesystem::is_directory(options.web_dir);
  if (have_web) {
    server.set_mount_point("/", options.web_dir);
  }
  add(route("get", "/"), [](Req, Res res, Body) {
    res.set_content(std::string(kNoDashboard), "text/html; charset=utf-8");
  });
}

void RestServer::Impl::stream(const httplib::Request& req, httplib::Response& res) {
  if (streams.fetch_add(1) >= options.max_streams) {
    streams.fetch_sub(1);
    res.set_header("Retry-After", "1");
    throw ApiError(503, "too_many_streams",
                   "already " + std::to_string(options.max_streams) +
                       " telemetry streams open; try again later");
  }
  // Resume after Last-Event-ID (what EventSource sends on reconnect) or ?since=; otherwise start
  // with the next sample.
  struct State {
    std::uint64_t after = 0;
    std::chrono::steady_clock::time_point last_write;
    bool opened = false;
    std::string restarted_from;  ///< the earlier run a client resumed from; empty: this run's
  };
  auto state = std::make_shared<State>();
  try {
    // `<sequence>` or `<sequence>@<run>`: a run that is not this one starts afresh.
    const std::string last_id = req.get_header_value("Last-Event-ID");
    if (!last_id.empty()) {
      const auto at = last_id.find('@');
      const std::string_view digits = std::string_view(last_id).substr(0, at);
      const auto [end, ec] =
          std::from_chars(digits.data(), digits.data() + digits.size(), state->after);
      const std::string run = at == std::string::npos ? std::string() : last_id.substr(at + 1);
      const bool valid_run = run.size() <= 16 && std::all_of(run.begin(), run.end(), [](char c) {
                               return std::isxdigit(static_cast<unsigned char>(c)) != 0;
                             });
      if (ec != std::errc{} || end != digits.data() + digits.size() || digits.empty() ||
          !valid_run) {
        throw ApiError(400, "invalid_header",
                       "Last-Event-ID: expected a sample sequence number, or the id of an event "
                       "(sequence@run)");
      }
      if (!run.empty() && run != run_id) {
        state->restarted_from = run;
        state->after = backend.newest_sequence();
      }
    } else if (req.has_param("since")) {
      state->after = query_number(req, "since", 0, 0, UINT64_MAX);
    } else {
      state->after = backend.newest_sequence();
    }
  } catch (...) {
    streams.fetch_sub(1);
    throw;
  }
  res.set_header("Cache-Control", "no-store");
  res.set_header("X-Accel-Buffering", "no");
  res.set_chunked_content_provider(
      "text/event-stream",
      [this, state](std::size_t /*offset*/, httplib::DataSink& sink) {
        if (stopping.load()) {
          sink.done();
          return true;
        }
        std::string out;
        if (!state->opened) {
          state->opened = true;
          out = "retry: 1000\n\n";
          if (!state->restarted_from.empty()) {
            // The client's last event is of an earlier run (the daemon restarted): its
            // sequence numbers mean nothing here; the stream starts with this run's next sample.
            out += "event: restart\ndata: {\"previous_run\":\"" + state->restarted_from +
                   R"(","run":")" + run_id + R"(","resumed_at":)" +
                   std::to_string(state->after + 1) + "}\n\n";
          }
        }
        const auto events = backend.telemetry(state->after, 512, std::chrono::milliseconds(100));
        if (!events.empty() && events.front().sequence > state->after + 1) {
          // The history no longer holds what the client missed: say so rather than hide it.
          out += "event: gap\ndata: {\"after\":" + std::to_string(state->after) +
                 ",\"resumed_at\":" + std::to_string(events.front().sequence) + "}\n\n";
        }
        for (const auto& e : events) {
          out += "id: " + std::to_string(e.sequence) + "@" + run_id + "\ndata: " + e.json + "\n\n";
          state->after = e.sequence;
        }
        const auto now = std::chrono::steady_clock::now();
        if (out.empty() && now - state->last_write > std::chrono::seconds(1)) {
          out = ": keep-alive\n\n";  // finds closed connections when no samples flow
        }
        if (out.empty()) {
          return true;
        }
        state->last_write = now;
        return sink.write(out.data(), out.size());
      },
      [this](bool /*success*/) { streams.fetch_sub(1); });
}

void RestServer::Impl::metrics(httplib::Response& res) {
  MetricsWriter out;
  backend.write_metrics(out);
  out.family("qbeam_http_requests_total", "counter", "HTTP requests answered, by status code.");
  for (std::size_t i = 0; i < requests.size(); ++i) {
    const std::string code =
        i < kCountedStatuses.size() ? std::to_string(kCountedStatuses[i]) : std::string("other");
    out.sample("qbeam_http_requests_total", "code=\"" + code + "\"",
               static_cast<double>(requests[i].load(std::memory_order_relaxed)));
  }
  out.gauge("qbeam_http_streams", "Telemetry event streams open now.",
            static_cast<double>(streams.load()));
  out.family("qbeam_build_info", "gauge", "The daemon's version; always 1.");
  out.sample("qbeam_build_info", "version=\"" + options.version + "\"", 1.0);
  res.set_content(out.text(), "text/plain; version=0.0.4; charset=utf-8");
}

RestServer::RestServer(Backend& backend, RestOptions options)
    : impl_(std::make_unique<Impl>(backend, std::move(options))) {}

RestServer::~RestServer() { stop(); }

void RestServer::start() {
  Impl& impl = *impl_;
  const RestOptions& options = impl.options;
  if (!is_loopback(options.address) && options.token.empty()) {
    throw std::runtime_error("refusing to serve the API on " + options.address +
                             " without a token: set one, or bind to 127.0.0.1");
  }
  for (std::size_t i = 0; i < kRoutes.size(); ++i) {
    const Route& r = kRoutes[i];
    impl.route_regex.emplace_back(path_regex(r.path));
    // "/" is the dashboard's index.html where a web directory is mounted.
    if (std::string_view(r.method) == "get" && std::string_view(r.path) != "/" &&
        std::string_view(r.path).find('{') == std::string_view::npos) {
      impl.exact_gets.emplace(r.path, i);
    }
  }
  const std::size_t threads =
      static_cast<std::size_t>(options.workers) + static_cast<std::size_t>(options.max_streams);
  const auto most = std::max(threads, static_cast<std::size_t>(options.max_connections));
  impl.server.new_task_queue = [threads, most] {
    return new ConnectionPool(threads, most);  // NOLINT: httplib owns it
  };
  impl.server.set_payload_max_length(options.body_limit_bytes);
  impl.server.set_read_timeout(5, 0);
  impl.server.set_write_timeout(5, 0);
  impl.server.set_keep_alive_timeout(5);
  // SO_REUSEADDR only: httplib's default adds SO_REUSEPORT, with which a second daemon on the same
  // port starts "fine" and the kernel shares the connections between the two.
  impl.server.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  impl.server.set_tcp_nodelay(true);  // small JSON answers: no 40 ms Nagle/delayed-ACK stalls
  impl.server.set_pre_routing_handler([&impl](const httplib::Request& req, httplib::Response& res) {
    return impl.pre_route(req, res);
  });
  impl.server.set_error_handler(httplib::Server::HandlerWithResponse(
      [&impl](const httplib::Request& req, httplib::Response& res) {
        return impl.on_error(req, res);
      }));
  impl.server.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, const std::exception_ptr& ep) {
        try {
          std::rethrow_exception(ep);
        } catch (const std::exception& e) {
          send_error(res, 500, "internal", e.what());
        } catch (...) {
          send_error(res, 500, "internal", "unknown error");
        }
      });
  impl.server.set_logger(
      [&impl](const httplib::Request&, const httplib::Response& res) { impl.count(res.status); });
  impl.install_routes();
  if (options.port == 0) {
    port_ = impl.server.bind_to_any_port(options.address);
  } else {
    port_ = impl.server.bind_to_port(options.address, options.port) ? options.port : -1;
  }
  if (port_ <= 0) {
    throw std::runtime_error("cannot listen on " + options.address + ":" +
                             std::to_string(options.port) + " (in use, or not an address here)");
  }
  thread_ = std::thread([&impl] { impl.server.listen_after_bind(); });
}

void RestServer::stop() {
  if (!impl_ || !thread_.joinable()) {
    return;
  }
  impl_->stopping.store(true);
  impl_->server.stop();
  thread_.join();
}

std::vector<RouteInfo> RestServer::routes() {
  std::vector<RouteInfo> out;
  out.reserve(kRoutes.size());
  for (const auto& r : kRoutes) {
    out.push_back(RouteInfo{r.method, r.path});
  }
  return out;
}

const std::string& RestServer::openapi() {
  static const std::string document(kOpenApiDocument);
  return document;
}

bool is_loopback(const std::string& address) {
  if (address == "localhost" || address == "::1") {
    return true;
  }
  in_addr v4{};
  if (inet_pton(AF_INET, address.c_str(), &v4) == 1) {
    return (ntohl(v4.s_addr) >> 24U) == 127U;
  }
  return false;
}

json parse_json_body(const std::string& body, int max_depth) {
  const json::parser_callback_t guard = [max_depth](int depth, json::parse_event_t event,
                                                    json& /*parsed*/) {
    if ((event == json::parse_event_t::object_start || event == json::parse_event_t::array_start) &&
        depth >= max_depth) {
      throw ApiError(400, "too_deep",
                     "the JSON body nests deeper than " + std::to_string(max_depth) + " levels");
    }
    return true;
  };
  try {
    return json::parse(body, guard);
  } catch (const json::parse_error& e) {
    throw ApiError(400, "invalid_json",
                   "the body is not JSON (at byte " + std::to_string(e.byte) + ")");
  } catch (const json::exception& e) {
    // e.g. a number out of range: 1e400
    throw ApiError(400, "invalid_json", std::string("the body is not usable JSON: ") + e.what());
  }
}

}  // namespace qbeam::api
