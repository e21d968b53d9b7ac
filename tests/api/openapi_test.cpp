// The OpenAPI document and the server's routes are the same list; the parser and metrics writer
// the routes rely on.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "qbeam/api/metrics_writer.hpp"
#include "qbeam/api/rest_server.hpp"

namespace qbeam::api {
namespace {

using nlohmann::json;

TEST(OpenApi, DocumentsEveryRouteAndNothingElse) {
  const json doc = json::parse(RestServer::openapi());
  EXPECT_EQ(doc.at("openapi"), "3.0.3");
  std::set<std::string> documented;
  for (const auto& [path, item] : doc.at("paths").items()) {
    for (const auto& [method, operation] : item.items()) {
      documented.insert(method + " " + path);
      EXPECT_TRUE(operation.contains("operationId")) << method << " " << path;
      EXPECT_TRUE(operation.at("responses").contains("200") ||
                  operation.at("responses").contains("202"))
          << method << " " << path;
    }
  }
  std::set<std::string> served;
  for (const auto& route : RestServer::routes()) {
    served.insert(route.method + " " + route.path);
  }
  EXPECT_EQ(documented, served);
}

TEST(OpenApi, MutatingOperationsButTheEstopDeclareTheBearerTokenAndItsErrors) {
  const json doc = json::parse(RestServer::openapi());
  for (const auto& [path, item] : doc.at("paths").items()) {
    for (const auto& [method, operation] : item.items()) {
      // The e-stop is taken without the token (a stop only makes the rig safer).
      const bool mutating = method != "get" && path != "/api/v1/estop";
      EXPECT_EQ(!operation.at("security").empty(), mutating) << method << " " << path;
      if (mutating) {
        for (const char* code : {"401", "403", "413"}) {
          EXPECT_TRUE(operation.at("responses").contains(code)) << method << " " << path << code;
        }
      }
    }
  }
}

TEST(JsonBody, RefusesNestingDeeperThanTheLimit) {
  EXPECT_NO_THROW(parse_json_body(std::string(32, '[') + std::string(32, ']'), 32));
  try {
    parse_json_body(std::string(33, '[') + std::string(33, ']'), 32);
    FAIL() << "33 levels accepted";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status(), 400);
    EXPECT_EQ(e.code(), "too_deep");
  }
  // A number beyond double (found by fuzz_json_body) is a 400 too, not an escaping exception.
  try {
    parse_json_body("[1e400]", 32);
    FAIL() << "1e400 accepted";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.code(), "invalid_json");
  }
  // Deep enough to overflow a recursive copy, refused without building it.
  EXPECT_THROW(parse_json_body(std::string(1'000'000, '['), 32), ApiError);
  try {
    parse_json_body("{\"a\": tru}", 32);
    FAIL();
  } catch (const ApiError& e) {
    EXPECT_EQ(e.code(), "invalid_json");
    EXPECT_NE(std::string(e.what()).find("byte"), std::string::npos);
  }
}

TEST(Loopback, OnlyLoopbackAddressesCount) {
  EXPECT_TRUE(is_loopback("127.0.0.1"));
  EXPECT_TRUE(is_loopback("127.1.2.3"));
  EXPECT_TRUE(is_loopback("::1"));
  EXPECT_TRUE(is_loopback("localhost"));
  EXPECT_FALSE(is_loopback("0.0.0.0"));
  EXPECT_FALSE(is_loopback("192.168.1.10"));
  EXPECT_FALSE(is_loopback("::"));
}

TEST(MetricsWriter, WritesFamiliesAndCumulativeHistograms) {
  MetricsWriter out;
  out.counter("x_total", "A count.\nSecond line \\ end", 3);
  const std::array<double, 2> bounds{1e-6, 5e-6};
  const std::array<std::uint64_t, 2> cumulative{1, 4};
  out.histogram("lat_seconds", "Latency.", bounds, cumulative, 6, 1.5e-5);
  EXPECT_EQ(out.text(),
            "# HELP x_total A count.\\nSecond line \\\\ end\n# TYPE x_total counter\nx_total 3\n"
            "# HELP lat_seconds Latency.\n# TYPE lat_seconds histogram\n"
            "lat_seconds_bucket{le=\"1e-06\"} 1\nlat_seconds_bucket{le=\"5e-06\"} 4\n"
            "lat_seconds_bucket{le=\"+Inf\"} 6\nlat_seconds_sum 1.5e-05\nlat_seconds_count 6\n");
}

}  // namespace
}  // namespace qbeam::api
