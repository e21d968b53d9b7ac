// An external agent on the real clock driving the real qbeamd on the fake Uno (docs/AGENTS.md):
// the frames written here by hand from the documented layout, not from the daemon's header, so
// that the wire format is checked by a second implementation of it.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

// Eigen (behind the fake's plant model) before httplib (api_fixture.hpp).
#include "support/fake_arduino.hpp"
// (keep this order)
#include "support/api_fixture.hpp"

namespace qbeam {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

constexpr std::uint32_t kMagic = 0x31414251;

/// Little-endian fields appended in order.
struct Frame {
  std::vector<unsigned char> bytes;
  explicit Frame(std::uint16_t type) {
    put(kMagic);
    put(type);
    put(std::uint16_t{1});
  }
  template <class T>
  Frame& put(T value) {
    const auto* p = reinterpret_cast<const unsigned char*>(&value);  // NOLINT: bytes
    bytes.insert(bytes.end(), p, p + sizeof value);
    return *this;
  }
};

/// The fields of an observation frame (112 bytes) this test reads.
struct Observation {
  std::uint64_t period = 0;
  std::uint64_t episode = 0;
  double position_m = 0.0;
  double angle_rad = 0.0;
  std::int32_t iteration = 0;
  std::uint64_t actions = 0;
  std::uint8_t end = 0;
  std::uint8_t mode = 0;
  bool placing = false;
};

template <class T>
T field(const unsigned char* frame, std::size_t at) {
  T value{};
  std::memcpy(&value, frame + at, sizeof value);
  return value;
}

class AgentClient {
 public:
  explicit AgentClient(const std::string& path) : fd_(::socket(AF_UNIX, SOCK_SEQPACKET, 0)) {
    sockaddr_un address{};
    address.sun_family = AF_UNIX;
    std::memcpy(address.sun_path, path.c_str(), path.size() + 1);
    // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
    connected_ = ::connect(fd_, reinterpret_cast<const sockaddr*>(&address), sizeof address) == 0;
    timeval timeout{5, 0};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  }
  AgentClient(const AgentClient&) = delete;
  AgentClient& operator=(const AgentClient&) = delete;
  AgentClient(AgentClient&&) = delete;
  AgentClient& operator=(AgentClient&&) = delete;
  ~AgentClient() { ::close(fd_); }

  [[nodiscard]] bool connected() const { return connected_; }
  void send(const Frame& frame) const {
    (void)::send(fd_, frame.bytes.data(), frame.bytes.size(), MSG_NOSIGNAL);
  }
  /// The next frame's type and bytes; type 0 on a timeout.
  std::pair<std::uint16_t, std::vector<unsigned char>> receive() const {
    std::array<unsigned char, 512> buffer{};
    const ssize_t n = ::recv(fd_, buffer.data(), buffer.size(), 0);
    if (n < 8) {
      return {0, {}};
    }
    return {field<std::uint16_t>(buffer.data(), 4),
            std::vector<unsigned char>(buffer.begin(), buffer.begin() + n)};
  }
  std::optional<Observation> observation() const {
    const auto [type, bytes] = receive();
    if (type != 6 || bytes.size() != 112) {
      return std::nullopt;
    }
    const unsigned char* f = bytes.data();
    Observation o;
    o.period = field<std::uint64_t>(f, 8);
    o.episode = field<std::uint64_t>(f, 16);
    o.position_m = field<double>(f, 40);
    o.angle_rad = field<double>(f, 56);
    o.iteration = field<std::int32_t>(f, 72);
    o.actions = field<std::uint64_t>(f, 80);
    o.end = field<std::uint8_t>(f, 104);
    o.mode = field<std::uint8_t>(f, 105);
    o.placing = field<std::uint8_t>(f, 107) != 0;
    return o;
  }

 private:
  int fd_;
  bool connected_ = false;
};

using AgentRig = test::ApiTest;

// The fake Uno at 20 ms: the agent's reset is a placement by the LQR on the rig, its actions are
// written a period after the observation they answer, and when it falls silent for longer than
// agent.deadline_misses the LQR takes the ball, and the agent, the status and the metrics say so.
TEST_F(AgentRig, OnTheRealClockItDrivesTheFakeUnoAndTheLqrTakesTheBallWhenItFallsSilent) {
  const auto rig = test::make_board(test::BoardKind::fake);
  test::Board& board = *rig;
  board.link_at(dir_ / "arduino");
  start({"--plant", "firmata", "--serial", (dir_ / "arduino").string(), "--set",
         "learn.period_s=0.02", "--set", "rig.banner_timeout_s=1", "--set",
         "rig.sample_timeout_periods=10", "--set", "agent.deadline_misses=100"});
  wait_status([](const json& s) { return s.at("plant").at("link") == "up"; }, 10s);
  const AgentClient agent((dir_ / "state" / "agent.sock").string());
  ASSERT_TRUE(agent.connected());
  Frame hello(1);
  hello.put(std::uint8_t{0}).put(std::uint8_t{2}).put(std::uint16_t{0}).put(std::int32_t{100000});
  hello.bytes.resize(hello.bytes.size() + 128, 0);  // no token
  agent.send(hello);
  const auto [welcome, welcome_bytes] = agent.receive();
  ASSERT_EQ(welcome, 2) << daemon_.log();
  EXPECT_EQ(field<double>(welcome_bytes.data(), 8), 0.02);               // period_s
  EXPECT_EQ(field<std::uint8_t>(welcome_bytes.data(), 8 + 64 + 13), 1);  // plant: firmata

  agent.send(Frame(4).put(std::uint64_t{0}).put(0.25));  // reset: carried to 25 cm
  std::optional<Observation> obs;
  const auto placed_by = std::chrono::steady_clock::now() + 60s;
  do {
    obs = agent.observation();
    ASSERT_TRUE(obs) << daemon_.log();
  } while ((obs->episode == 0 || obs->placing) && std::chrono::steady_clock::now() < placed_by);
  ASSERT_FALSE(obs->placing) << "the placement did not end";
  EXPECT_EQ(obs->iteration, 0);
  EXPECT_NEAR(obs->position_m, 0.25, 0.015);

  // 150 periods of a PD on the readings, each action answering the newest observation.
  double previous_m = obs->position_m;
  std::uint64_t sent = 0;
  for (int i = 0; i < 150; ++i) {
    const double v = (obs->position_m - previous_m) / 0.02;
    previous_m = obs->position_m;
    const double angle = std::clamp(1.0 * (0.2 - obs->position_m) - 0.5 * v, -0.3, 0.3);
    agent.send(Frame(5).put(obs->period).put(angle));
    ++sent;
    obs = agent.observation();
    ASSERT_TRUE(obs);
    ASSERT_EQ(obs->mode, 9) << "mode agent while it acts";
  }
  EXPECT_GT(obs->actions, sent / 2);
  EXPECT_EQ(obs->end, 0);

  // Silent: the LQR has the ball 100 periods later.
  std::this_thread::sleep_for(4s);
  std::optional<Observation> last;
  while (auto o = agent.observation()) {
    last = o;
    if (o->mode != 9) {
      break;
    }
  }
  ASSERT_TRUE(last);
  EXPECT_EQ(last->end, 4) << "fallback";
  EXPECT_EQ(last->mode, 5) << "lqr";
  const json st = get_json("/api/v1/status");
  EXPECT_EQ(st.at("mode"), "lqr");
  EXPECT_EQ(st.at("agent").at("last_end"), "fallback");
  EXPECT_EQ(st.at("agent").at("fallbacks"), 1);
  EXPECT_NE(st.at("agent").at("message").get<std::string>().find("100 periods in a row"),
            std::string::npos);
  const auto metrics = client().Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("qbeam_agent_fallbacks_total 1"), std::string::npos);
}

}  // namespace
}  // namespace qbeam
