// What a page elsewhere can make the operator's browser send, refused by name: hosts that are not
// the daemon's (DNS rebinding) and changes from foreign origins.
#include "qbeam/api/request_guard.hpp"

#include <gtest/gtest.h>

namespace qbeam::api {
namespace {

RequestHeaders request(std::string method, std::string host, std::string origin = "",
                       std::string referer = "", std::string forwarded = "") {
  return RequestHeaders{std::move(method), std::move(host), std::move(forwarded), std::move(origin),
                        std::move(referer)};
}

std::string code(const std::optional<Refusal>& refusal) {
  return refusal ? refusal->code : "passed";
}

TEST(RequestGuard, ParsesOriginsAndHostsStrictly) {
  EXPECT_EQ(parse_origin("HTTP://Bench.Local:80")->text(), "http://bench.local");
  EXPECT_EQ(parse_origin("https://[::1]:8443")->text(), "https://[::1]:8443");
  EXPECT_FALSE(parse_origin("null"));
  EXPECT_FALSE(parse_origin("http://a.example/path"));
  EXPECT_FALSE(parse_origin("http://user@a.example"));
  EXPECT_FALSE(parse_origin("ftp://a.example"));
  EXPECT_EQ(origin_of_url("http://127.0.0.1:8080/index.html?x=1")->text(), "http://127.0.0.1:8080");
  EXPECT_EQ(parse_host("[::1]:8080")->host, "::1");
  EXPECT_EQ(parse_host("LocalHost:8080")->port, 8080);
  EXPECT_FALSE(parse_host("evil.example:99999"));
  EXPECT_FALSE(parse_host("a b"));
  EXPECT_THROW(RequestGuard({"http://x/y"}, {}), std::invalid_argument);
  EXPECT_THROW(RequestGuard({}, {"bad host"}), std::invalid_argument);
}

TEST(RequestGuard, AnswersOnlyToLoopbackNamesAddressesAndConfiguredHosts) {
  const RequestGuard guard({}, {"bench.lab"});
  for (const char* host : {"127.0.0.1:8080", "localhost:8080", "[::1]:8080", "192.168.1.20:8080",
                           "bench.lab:8080", ""}) {
    EXPECT_EQ(code(guard.check(request("GET", host))), "passed") << host;
  }
  // DNS rebinding: a name the attacker controls, now resolving to 127.0.0.1.
  for (const char* method : {"GET", "POST", "PUT"}) {
    EXPECT_EQ(code(guard.check(request(method, "evil.example:8080"))), "untrusted_host") << method;
  }
  EXPECT_EQ(code(guard.check(request("GET", "127.0.0.1:8080", "", "", "evil.example"))),
            "untrusted_host");
  EXPECT_EQ(code(guard.check(request("GET", "127.0.0.1:8080", "", "", "bench.lab"))), "passed");
  // A proxy chain: the first host counts; an empty first entry is no host at all.
  EXPECT_EQ(code(guard.check(request("GET", "127.0.0.1:8080", "", "", " bench.lab, evil.example"))),
            "passed");
  EXPECT_EQ(code(guard.check(request("GET", "127.0.0.1:8080", "", "", ", evil.example"))),
            "untrusted_host");
  EXPECT_EQ(code(guard.check(request("GET", "127.0.0.1:8080", "", "", "   "))), "untrusted_host");
}

TEST(RequestGuard, ChangesComeFromTheDaemonsOwnPagesConfiguredOriginsOrNoPageAtAll) {
  const RequestGuard guard({"https://ops.lab"}, {"bench.lab"});
  // curl and scripts: no Origin, no Referer.
  EXPECT_EQ(code(guard.check(request("POST", "127.0.0.1:8080"))), "passed");
  // The dashboard, from the daemon itself.
  EXPECT_EQ(code(guard.check(request("POST", "127.0.0.1:8080", "http://127.0.0.1:8080"))),
            "passed");
  EXPECT_EQ(code(guard.check(request("PUT", "localhost:8080", "", "http://localhost:8080/"))),
            "passed");
  // Behind a proxy that names the public host.
  EXPECT_EQ(
      code(guard.check(request("POST", "127.0.0.1:8080", "https://bench.lab", "", "bench.lab"))),
      "passed");
  EXPECT_EQ(code(guard.check(request("PATCH", "127.0.0.1:8080", "https://ops.lab"))), "passed");
  // A page elsewhere: another site, another port on this machine, a sandboxed page.
  for (const char* origin :
       {"http://evil.example", "http://127.0.0.1:9999", "null", "http://localhost:8080.evil"}) {
    EXPECT_EQ(code(guard.check(request("POST", "127.0.0.1:8080", origin))), "cross_origin")
        << origin;
  }
  EXPECT_EQ(code(guard.check(request("DELETE", "127.0.0.1:8080", "", "http://evil.example/x"))),
            "cross_origin");
  EXPECT_EQ(code(guard.check(request("OPTIONS", "127.0.0.1:8080", "http://evil.example"))),
            "cross_origin");
  // Reads stay open to any page (the browser keeps their answers from it).
  EXPECT_EQ(code(guard.check(request("GET", "127.0.0.1:8080", "http://evil.example"))), "passed");
  EXPECT_EQ(guard.granted("HTTPS://ops.lab:443"), "https://ops.lab");
  EXPECT_FALSE(guard.granted("http://evil.example"));
}

}  // namespace
}  // namespace qbeam::api
