#pragma once
/// @file The REST server: version 1 of the HTTP API over a Backend, with its limits, auth, error
/// bodies, the telemetry event stream, /metrics and the dashboard's static files.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "qbeam/api/backend.hpp"

namespace qbeam::api {

struct RestOptions {
  std::string address = "127.0.0.1";
  int port = 8080;  ///< 0: any free port (see RestServer::port())
  /// Bearer token for every mutating request; empty = none (refused on a non-loopback address).
  std::string token;
  std::string web_dir;  ///< static files at /; empty or missing = none
  int max_streams = 4;  ///< concurrent telemetry streams; more get 503
  int workers = 8;      ///< request threads besides those reserved for streams, kept ready
  /// Connections served at once (a thread each, made when all are busy, ended when idle); more
  /// wait for a free thread.
  int max_connections = 64;
  std::size_t body_limit_bytes = std::size_t{1} << 20U;
  int max_json_depth = 32;
  std::string version;  ///< reported in qbeam_build_info
  /// Origins (scheme://host[:port]) whose pages may send mutating requests, granted CORS.
  std::vector<std::string> allowed_origins;
  /// Host names the daemon answers to besides loopback names and IP addresses (a reverse
  /// proxy's public name, the bench PC's name on the LAN).
  std::vector<std::string> allowed_hosts;
};

/// One route as the OpenAPI document names it.
struct RouteInfo {
  std::string method;  ///< lower case: get, put, post, patch, delete
  std::string path;    ///< OpenAPI template, e.g. /api/v1/trials/{id}
};

class RestServer {
 public:
  RestServer(Backend& backend, RestOptions options);
  RestServer(const RestServer&) = delete;
  RestServer& operator=(const RestServer&) = delete;
  RestServer(RestServer&&) = delete;
  RestServer& operator=(RestServer&&) = delete;
  ~RestServer();

  /// Binds and starts serving on a thread of its own. Throws std::runtime_error naming the
  /// reason (address in use, non-loopback without a token, …).
  void start();
  /// Ends every stream, stops accepting and joins the server's threads.
  void stop();
  /// The bound port (after start()).
  [[nodiscard]] int port() const { return port_; }
  [[nodiscard]] static std::vector<RouteInfo> routes();
  /// The OpenAPI 3 document of every route.
  [[nodiscard]] static const std::string& openapi();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::thread thread_;
  int port_ = 0;
};

/// Whether `address` is a loopback address (127.0.0.0/8, ::1, localhost).
bool is_loopback(const std::string& address);

/// Parses a request body as JSON, refusing nesting deeper than `max_depth` (nlohmann-json copies
/// and dumps recursively). Throws ApiError 400 naming the byte or the depth.
nlohmann::json parse_json_body(const std::string& body, int max_depth);

}  // namespace qbeam::api
