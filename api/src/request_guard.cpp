#include "qbeam/api/request_guard.hpp"

#include <arpa/inet.h>

#include <algorithm>
#include <charconv>
#include <stdexcept>

namespace qbeam::api {
namespace {

std::string lower(std::string_view text) {
  std::string out(text);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

bool valid_name(std::string_view host) {
  // A DNS name: letters, digits, hyphens and dots.
  return !host.empty() && host.size() <= 253 && std::all_of(host.begin(), host.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '-' || c == '.';
  });
}

bool is_ip_literal(const std::string& host) {
  in_addr v4{};
  in6_addr v6{};
  return inet_pton(AF_INET, host.c_str(), &v4) == 1 || inet_pton(AF_INET6, host.c_str(), &v6) == 1;
}

int default_port(std::string_view scheme) { return scheme == "https" ? 443 : 80; }

}  // namespace

std::string WebOrigin::text() const {
  const bool v6 = host.find(':') != std::string::npos;
  std::string out = scheme + "://" + (v6 ? "[" + host + "]" : host);
  if (port != 0) {
    out += ":" + std::to_string(port);
  }
  return out;
}

std::optional<HostPort> parse_host(std::string_view text) {
  HostPort out;
  std::string_view port_text;
  if (!text.empty() && text.front() == '[') {
    const auto close = text.find(']');
    if (close == std::string_view::npos) {
      return std::nullopt;
    }
    out.host = lower(text.substr(1, close - 1));
    const std::string_view rest = text.substr(close + 1);
    if (!rest.empty() && rest.front() != ':') {
      return std::nullopt;
    }
    port_text = rest.empty() ? rest : rest.substr(1);
    in6_addr v6{};
    if (inet_pton(AF_INET6, out.host.c_str(), &v6) != 1) {
      return std::nullopt;
    }
  } else {
    const auto colon = text.find(':');
    out.host = lower(text.substr(0, colon));
    port_text = colon == std::string_view::npos ? std::string_view() : text.substr(colon + 1);
    if (!valid_name(out.host)) {
      return std::nullopt;
    }
  }
  if (!port_text.empty()) {
    const auto [end, ec] =
        std::from_chars(port_text.data(), port_text.data() + port_text.size(), out.port);
    if (ec != std::errc{} || end != port_text.data() + port_text.size() || out.port < 1 ||
        out.port > 65535) {
      return std::nullopt;
    }
  }
  return out;
}

std::optional<WebOrigin> parse_origin(std::string_view text) {
  const auto sep = text.find("://");
  if (sep == std::string_view::npos) {
    return std::nullopt;
  }
  WebOrigin out;
  out.scheme = lower(text.substr(0, sep));
  if (out.scheme != "http" && out.scheme != "https") {
    return std::nullopt;
  }
  const std::string_view authority = text.substr(sep + 3);
  if (authority.find_first_of("/?#@") != std::string_view::npos) {
    return std::nullopt;  // an origin has no path, query, fragment or user
  }
  const auto host = parse_host(authority);
  if (!host) {
    return std::nullopt;
  }
  out.host = host->host;
  out.port = host->port == default_port(out.scheme) ? 0 : host->port;
  return out;
}

std::optional<WebOrigin> origin_of_url(std::string_view url) {
  const auto sep = url.find("://");
  if (sep == std::string_view::npos) {
    return std::nullopt;
  }
  const auto end = url.find_first_of("/?#", sep + 3);
  return parse_origin(url.substr(0, end));
}

/// Every entry of a configured list through `parse`; throws naming the first that does not.
template <class Parse>
auto parse_all(const std::vector<std::string>& texts, Parse parse, const char* key,
               const char* expected) {
  std::vector<typename decltype(parse(std::string_view()))::value_type> out;
  for (const auto& text : texts) {
    auto parsed = parse(text);
    if (!parsed) {
      throw std::invalid_argument(std::string(key) + ": '" + text + "' is not " + expected);
    }
    out.push_back(*parsed);
  }
  return out;
}

bool is_mutating(std::string_view method) {
  return method == "POST" || method == "PUT" || method == "PATCH" || method == "DELETE";
}

RequestGuard::RequestGuard(const std::vector<std::string>& allowed_origins,
                           const std::vector<std::string>& allowed_hosts)
    : origins_(parse_all(allowed_origins, parse_origin, "api.allowed_origins",
                         "an origin such as http://bench.local:8080")),
      hosts_(parse_all(allowed_hosts, parse_host, "api.allowed_hosts",
                       "a host name, optionally with :port")) {}

bool RequestGuard::trusted_host(const HostPort& host) const {
  // An IP address cannot be rebound; a loopback name resolves here alone.
  if (host.host == "localhost" || is_ip_literal(host.host)) {
    return true;
  }
  return std::any_of(hosts_.begin(), hosts_.end(), [&](const HostPort& allowed) {
    return allowed.host == host.host && (allowed.port == 0 || allowed.port == host.port);
  });
}

std::optional<std::string> RequestGuard::granted(std::string_view origin) const {
  const auto parsed = parse_origin(origin);
  if (!parsed || std::find(origins_.begin(), origins_.end(), *parsed) == origins_.end()) {
    return std::nullopt;
  }
  return parsed->text();
}

std::optional<Refusal> RequestGuard::check(const RequestHeaders& request) const {
  // The host the browser asked for: a proxy's X-Forwarded-Host when there is one, which must be
  // trusted too.
  std::optional<HostPort> asked;
  for (const std::string* header : {&request.host, &request.forwarded_host}) {
    if (header->empty()) {
      continue;
    }
    // A proxy chain lists hosts: the first is the one the browser asked for.
    std::string_view first = std::string_view(*header).substr(0, header->find(','));
    first.remove_prefix(std::min(first.find_first_not_of(' '), first.size()));
    auto host = parse_host(first);
    if (!host || !trusted_host(*host)) {
      return Refusal{403, "untrusted_host",
                     "this daemon does not answer to the host '" + *header +
                         "' (loopback names, IP addresses and api.allowed_hosts only: a page "
                         "elsewhere could otherwise reach it through DNS rebinding)"};
    }
    asked = host;
  }
  // A preflight asks on behalf of a mutating request: it is judged as one.
  if (!is_mutating(request.method) && request.method != "OPTIONS") {
    return std::nullopt;
  }
  std::optional<WebOrigin> origin;
  std::string named;
  if (!request.origin.empty()) {
    named = request.origin;
    origin = parse_origin(request.origin);
  } else if (!request.referer.empty()) {
    named = request.referer;
    origin = origin_of_url(request.referer);
  } else {
    return std::nullopt;  // curl and scripts send neither
  }
  if (origin) {
    if (std::find(origins_.begin(), origins_.end(), *origin) != origins_.end()) {
      return std::nullopt;
    }
    // The daemon's own pages: the origin names the host (and port) the request was sent to.
    const int port = origin->port == 0 ? default_port(origin->scheme) : origin->port;
    if (asked && origin->host == asked->host &&
        port == (asked->port == 0 ? default_port(origin->scheme) : asked->port)) {
      return std::nullopt;
    }
  }
  return Refusal{403, "cross_origin",
                 "a " + request.method + " from the page at '" + named +
                     "' is refused: only the daemon's own pages and api.allowed_origins may "
                     "change anything (requests without an Origin, such as curl's, pass)"};
}

}  // namespace qbeam::api
