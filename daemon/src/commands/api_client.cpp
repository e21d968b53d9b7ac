#include "commands/api_client.hpp"

#include <chrono>

// httplib last: its system headers define macros other headers trip on.
#include <httplib.h>

namespace qbeam::daemon {

using nlohmann::json;

namespace {

/// The answer's JSON, or ApiRefused naming `what` and why.
json answer_of(const std::string& url, const std::string& what, const httplib::Result& res) {
  if (!res) {
    throw ApiRefused{what + ": no answer from " + url + " (" + httplib::to_string(res.error()) +
                     "); is qbeamd serve running there?"};
  }
  json body = json::parse(res->body, nullptr, false);
  if (res->status / 100 != 2) {
    std::string why = res->body;
    if (body.is_object() && body.contains("error") && body.at("error").is_object()) {
      const json& e = body.at("error");
      why = e.value("code", "") + ": " + e.value("message", "");
    }
    throw ApiRefused{what + ": " + std::to_string(res->status) + " " + why};
  }
  if (body.is_discarded()) {
    throw ApiRefused{what + ": the answer is not JSON"};
  }
  return body;
}

}  // namespace

ApiClient::ApiClient(const std::string& url, double timeout_s, std::string token)
    : url_(url), client_(std::make_unique<httplib::Client>(url)), token_(std::move(token)) {
  if (!client_->is_valid()) {
    throw UsageError{"--to: '" + url_ + "' is not an http:// URL (e.g. http://127.0.0.1:8080)"};
  }
  const auto timeout = std::chrono::duration_cast<std::chrono::microseconds>(
      std::chrono::duration<double>(timeout_s));
  client_->set_connection_timeout(std::chrono::seconds(5));
  client_->set_read_timeout(timeout);
  client_->set_write_timeout(timeout);
}

ApiClient::~ApiClient() = default;

json ApiClient::put(const std::string& route, const std::string& body) {
  httplib::Headers headers;
  if (!token_.empty()) {
    headers.emplace("Authorization", "Bearer " + token_);
  }
  const httplib::Result res = client_->Put("/api/v1/" + route, headers, body, "application/json");
  return answer_of(url_, "PUT /api/v1/" + route, res);
}

json ApiClient::get(const std::string& route) {
  const httplib::Result res = client_->Get("/api/v1/" + route);
  return answer_of(url_, "GET /api/v1/" + route, res);
}

}  // namespace qbeam::daemon
