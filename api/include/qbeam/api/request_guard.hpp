#pragma once
/// @file Which requests a web page elsewhere could make the operator's browser send, refused
/// before any handler runs: a Host that is not this daemon's (DNS rebinding) and a mutating
/// request from a foreign Origin (cross-site requests, "simple" ones included).

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace qbeam::api {

/// scheme://host[:port], lower case, the scheme's default port left out.
struct WebOrigin {
  std::string scheme;  ///< http or https
  std::string host;    ///< a name, an IPv4 address, or an IPv6 address without brackets
  int port = 0;        ///< 0: the scheme's default

  [[nodiscard]] std::string text() const;
  bool operator==(const WebOrigin&) const = default;
};

/// A Host (or X-Forwarded-Host) header: the name or address and the port, if any.
struct HostPort {
  std::string host;  ///< lower case; IPv6 without brackets
  int port = 0;      ///< 0: none given
};

/// "http://bench.local:8080" → its parts; nothing when it is not an http(s) origin (a path, a
/// user, an unknown scheme, "null").
std::optional<WebOrigin> parse_origin(std::string_view text);
/// The origin of a URL such as a Referer: "https://a.example/page?x" → https://a.example.
std::optional<WebOrigin> origin_of_url(std::string_view url);
/// "localhost:8080", "[::1]:8080", "127.0.0.1" → parts; nothing when malformed.
std::optional<HostPort> parse_host(std::string_view text);

/// POST, PUT, PATCH and DELETE: the methods that change something.
bool is_mutating(std::string_view method);

/// Why a request is refused: an HTTP status, a stable code, a sentence.
struct Refusal {
  int status = 403;
  std::string code;
  std::string message;
};

/// The request's headers the guard reads (empty: absent).
struct RequestHeaders {
  std::string method;  ///< upper case
  std::string host;
  std::string forwarded_host;  ///< X-Forwarded-Host, set by a reverse proxy
  std::string origin;
  std::string referer;
};

class RequestGuard {
 public:
  /// `allowed_origins`: origins (scheme://host[:port]) whose pages may send mutating requests
  /// and are granted CORS; `allowed_hosts`: names (host or host:port) the daemon answers to
  /// besides loopback names and IP addresses. Throws std::invalid_argument naming a malformed
  /// entry.
  RequestGuard(const std::vector<std::string>& allowed_origins,
               const std::vector<std::string>& allowed_hosts);

  /// Nothing when the request may proceed; else 403 untrusted_host or cross_origin.
  [[nodiscard]] std::optional<Refusal> check(const RequestHeaders& request) const;
  /// The configured origin `origin` names, as configured (a CORS grant goes to those alone, and
  /// never echoes request text); nothing when it is not one of api.allowed_origins.
  [[nodiscard]] std::optional<std::string> granted(std::string_view origin) const;

 private:
  [[nodiscard]] bool trusted_host(const HostPort& host) const;

  std::vector<WebOrigin> origins_;
  std::vector<HostPort> hosts_;
};

}  // namespace qbeam::api
