#pragma once
/// @file A running daemon's API as the offline commands use it (deploy, commission): JSON over
/// HTTP, with the token when there is one; an answer that is not 2xx becomes ApiRefused, naming
/// the route, the status and the daemon's code and sentence.

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "common/error.hpp"

namespace httplib {
class Client;
}

namespace qbeam::daemon {

/// The daemon answered with an error, or not at all: exit status 1.
class ApiRefused : public Error {
 public:
  explicit ApiRefused(const std::string& message) : Error(message, 1) {}
};

class ApiClient {
 public:
  /// Throws UsageError when `url` is not an http:// URL. `timeout_s` is per request.
  ApiClient(const std::string& url, double timeout_s, std::string token);
  ApiClient(const ApiClient&) = delete;
  ApiClient& operator=(const ApiClient&) = delete;
  ApiClient(ApiClient&&) = delete;
  ApiClient& operator=(ApiClient&&) = delete;
  ~ApiClient();

  /// PUTs `body` to /api/v1/`route`; the answer, or ApiRefused.
  nlohmann::json put(const std::string& route, const std::string& body);
  /// GETs /api/v1/`route` (a query string may follow); the answer, or ApiRefused.
  nlohmann::json get(const std::string& route);

 private:
  std::string url_;
  std::unique_ptr<httplib::Client> client_;
  std::string token_;
};

}  // namespace qbeam::daemon
