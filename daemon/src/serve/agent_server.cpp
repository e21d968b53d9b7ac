#include "serve/agent_server.hpp"

#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include "common/log.hpp"
#include "serve/agent_protocol.hpp"

namespace qbeam::daemon {
namespace {

namespace fs = std::filesystem;
using agent::FrameReader;
using agent::FrameType;
using agent::FrameWriter;

/// How long a lock-step reply may take before the agent is told the loop did not answer.
constexpr int kReplyTimeout_ms = 5000;

/// Why the loop did not enter mode agent, from the status after the start command.
std::string refusal(const LoopStatus& st, AgentClock clock, PlantKind plant) {
  if (clock == AgentClock::kLockStep && plant != PlantKind::kSim) {
    return "lock-step needs the simulated plant: the rig runs on the real clock (clock 0)";
  }
  switch (st.mode) {
    case Mode::kLearn:
      return "the daemon is learning: stop the session first (POST /api/v1/trials/stop)";
    case Mode::kSafe:
      return "the loop is in safe (" +
             std::string(kFaultNames[static_cast<std::size_t>(st.fault)]) +
             "): reset it first (POST /api/v1/fault/reset)";
    case Mode::kIdentify:
      return "an identification is recording: wait for it or stop it";
    default:
      break;
  }
  if (!st.plant_ready) {
    return "the plant is not ready (the rig's link is not up)";
  }
  return "the loop refused mode agent (mode " + std::string(mode_name(st.mode)) + ")";
}

bool same_token(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) {
    return false;
  }
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  }
  return diff == 0;
}

void send_frame(int fd, const FrameWriter& frame, bool wait) {
  const auto bytes = frame.bytes();
  (void)::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL | (wait ? 0 : MSG_DONTWAIT));
}

/// An error frame: the code and the sentence saying what was wrong.
void send_error(int fd, int code, const std::string& message) {
  FrameWriter frame(FrameType::kError);
  frame.put(static_cast<std::uint16_t>(code))
      .put(static_cast<std::uint16_t>(0))
      .put(static_cast<std::uint32_t>(0))
      .put_text(message, agent::kErrorMessageSize);
  send_frame(fd, frame, true);
}

}  // namespace

AgentServer::AgentServer(LoopHandle& loop, Settings settings)
    : loop_(loop), channel_(loop.agent()), settings_(std::move(settings)) {
  const std::string& path = settings_.path;
  if (path.size() >= sizeof(sockaddr_un::sun_path)) {
    throw std::runtime_error("agent socket " + path + ": the path is too long");
  }
  std::error_code ec;
  const fs::file_status existing = fs::symlink_status(path, ec);
  if (fs::exists(existing)) {
    if (!fs::is_socket(existing)) {
      throw std::runtime_error("agent socket " + path +
                               ": something that is not a socket is there");
    }
    fs::remove(path, ec);  // a socket an earlier daemon left
  }
  listen_fd_ = ::socket(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) {
    throw std::runtime_error("agent socket: " + std::string(std::strerror(errno)));
  }
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  std::memcpy(address.sun_path, path.c_str(), path.size() + 1);
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  if (::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0 ||
      ::chmod(path.c_str(), 0660) != 0 || ::listen(listen_fd_, 2) != 0) {
    const std::string why = std::strerror(errno);
    ::close(listen_fd_);
    throw std::runtime_error("agent socket " + path + ": " + why);
  }
  sequence_ = channel_.action.read().sequence;
  thread_ = std::thread([this] { run(); });
}

AgentServer::~AgentServer() {
  stop_.signal();
  if (thread_.joinable()) {
    thread_.join();
  }
  ::close(listen_fd_);
  std::error_code ec;
  fs::remove(settings_.path, ec);
}

void AgentServer::run() {
  for (;;) {
    std::array<pollfd, 2> fds{pollfd{listen_fd_, POLLIN, 0}, pollfd{stop_.fd(), POLLIN, 0}};
    if (::poll(fds.data(), fds.size(), -1) < 0 && errno != EINTR) {
      return;
    }
    if ((fds[1].revents & POLLIN) != 0) {
      return;
    }
    if ((fds[0].revents & POLLIN) != 0) {
      const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
      if (fd >= 0) {
        serve(fd);
        ::close(fd);
      }
    }
  }
}

void AgentServer::serve(int fd) {
  hello_ = false;
  sent_any_ = false;
  std::array<unsigned char, agent::kLargestFrame + 1> buffer{};
  for (;;) {
    std::array<pollfd, 4> fds{pollfd{fd, POLLIN, 0},
                              pollfd{channel_.observation_ready.fd(), POLLIN, 0},
                              pollfd{stop_.fd(), POLLIN, 0}, pollfd{listen_fd_, POLLIN, 0}};
    if (::poll(fds.data(), fds.size(), -1) < 0 && errno != EINTR) {
      break;
    }
    if ((fds[2].revents & POLLIN) != 0) {
      break;  // the daemon is stopping
    }
    if ((fds[3].revents & POLLIN) != 0) {
      const int other = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
      if (other >= 0) {
        // Its hello read first: a connection closed with a frame unread is reset, and the
        // refusal with it.
        pollfd hello{other, POLLIN, 0};
        if (::poll(&hello, 1, 100) > 0) {
          (void)::recv(other, buffer.data(), buffer.size(), MSG_DONTWAIT);
        }
        send_error(other, 409, "another agent is connected; one at a time");
        ::close(other);
      }
    }
    if ((fds[1].revents & POLLIN) != 0) {
      (void)channel_.observation_ready.drain();
      if (hello_ && clock_ == AgentClock::kRealTime) {
        stream(fd);
      }
    }
    if ((fds[0].revents & (POLLIN | POLLHUP | POLLERR)) != 0) {
      const ssize_t n = ::recv(fd, buffer.data(), buffer.size(), 0);
      if (n <= 0 || !on_frame(fd, std::span<const unsigned char>(buffer.data(),
                                                                 static_cast<std::size_t>(n)))) {
        break;
      }
    }
  }
  leave();
}

bool AgentServer::on_frame(int fd, std::span<const unsigned char> frame) {
  const agent::Header header = agent::read_header(frame);
  if (!header.type) {
    send_error(fd, 400, header.error);
    return false;
  }
  if (!hello_) {
    if (*header.type != FrameType::kHello) {
      send_error(fd, 400, "the first frame must be hello (type 1)");
      return false;
    }
    return on_hello(fd, frame);
  }
  FrameReader r(frame.subspan(agent::kHeaderSize));
  switch (*header.type) {
    case FrameType::kHello:
      send_error(fd, 400, "hello: this connection said hello already");
      return false;
    case FrameType::kBye:
      return false;
    case FrameType::kReset: {
      AgentAction reset;
      reset.reset = true;
      reset.reset_seed = r.get<std::uint64_t>();
      reset.reset_start_m = r.get<double>();
      const double length = loop_.config().plant.beam_length_m;
      if (!std::isfinite(reset.reset_start_m) ||
          (reset.reset_start_m >= 0.0 && reset.reset_start_m > length)) {
        send_error(fd, 400,
                   "reset: start_m " + std::to_string(reset.reset_start_m) +
                       " is not on the beam (0 to " + std::to_string(length) +
                       " m; negative: at random)");
        return true;
      }
      if (last_.mode != Mode::kAgent) {
        send_error(fd, 409,
                   "reset: the loop left mode agent (now " + std::string(mode_name(last_.mode)) +
                       "): connect again");
        return true;
      }
      const std::uint64_t sequence = write_action(reset);
      return clock_ != AgentClock::kLockStep || reply_lockstep(fd, sequence, true);
    }
    case FrameType::kAct: {
      AgentAction act;
      act.period = r.get<std::uint64_t>();
      act.angle_rad = r.get<double>();
      if (!std::isfinite(act.angle_rad)) {
        send_error(fd, 400, "act: angle_rad is not a finite number");
        return true;
      }
      if (clock_ == AgentClock::kLockStep && (last_.mode != Mode::kAgent || !episode_running_)) {
        send_error(fd, 409,
                   last_.mode != Mode::kAgent
                       ? "act: the loop left mode agent (now " +
                             std::string(mode_name(last_.mode)) + "): connect again"
                       : "act: no episode is running; reset first");
        return true;
      }
      const std::uint64_t sequence = write_action(act);
      return clock_ != AgentClock::kLockStep || reply_lockstep(fd, sequence, false);
    }
    default:
      send_error(fd, 400, "unexpected frame");
      return false;
  }
}

bool AgentServer::on_hello(int fd, std::span<const unsigned char> frame) {
  FrameReader r(frame.subspan(agent::kHeaderSize));
  const auto clock = r.get<std::uint8_t>();
  const auto rules = r.get<std::uint8_t>();  // bit 0: the settle rule ends; bit 1: end stops do
  (void)r.get<std::uint16_t>();
  const auto max_iterations = r.get<std::int32_t>();
  const std::string token = r.get_text(agent::kTokenSize);
  if (!settings_.token.empty() && !same_token(token, settings_.token)) {
    send_error(fd, 401,
               token.empty() ? "hello: this daemon needs the API's bearer token"
                             : "hello: the token is not the API's bearer token");
    return false;
  }
  if (clock > 1 || rules > 3 || max_iterations < 0 || max_iterations > 100000000) {
    send_error(fd, 400,
               clock > 1 ? "hello: clock " + std::to_string(clock) +
                               " is not 0 (real time) or 1 (lock-step)"
               : rules > 3 ? "hello: rules " + std::to_string(rules) +
                                 " has bits beyond 1 (settle ends) and 2 (end stops end)"
                           : "hello: max_iterations " + std::to_string(max_iterations) +
                                 " is not 0 (the daemon's learn.max_iterations) to 1e8");
    return false;
  }
  clock_ = clock == 1 ? AgentClock::kLockStep : AgentClock::kRealTime;
  const PlantKind plant = loop_.plant().kind();
  const std::uint64_t ticket =
      loop_.post(cmd::StartAgent{clock_, (rules & 1U) != 0, (rules & 2U) != 0, max_iterations,
                                 settings_.deadline_misses, settings_.fallback});
  const std::optional<LoopStatus> st = ticket == 0 ? std::nullopt : loop_.wait_applied(ticket);
  if (!st || st->mode != Mode::kAgent) {
    send_error(fd, 409, st ? refusal(*st, clock_, plant) : "the loop did not take the command");
    return false;
  }
  hello_ = true;
  episode_running_ = false;
  last_ = channel_.observation.read();
  sent_period_ = last_.period;
  sent_any_ = false;
  const ExperimentConfig& config = loop_.config();
  const LearningSpace& space = loop_.space();
  FrameWriter welcome(FrameType::kWelcome);
  welcome.put(config.learn.period_s)
      .put(config.plant.beam_length_m)
      .put(config.learn.setpoint_m)
      .put(config.learn.action_limit_rad)
      .put(space.goal_lo_m())
      .put(space.goal_hi_m())
      .put(config.learn.start_min_m)
      .put(config.learn.start_max_m)
      .put(static_cast<std::int32_t>(max_iterations > 0 ? max_iterations
                                                        : config.learn.max_iterations))
      .put(static_cast<std::int32_t>(config.learn.settle_iterations))
      .put(static_cast<std::int32_t>(settings_.deadline_misses))
      .put(static_cast<std::uint8_t>(clock_))
      .put(static_cast<std::uint8_t>(plant))
      .put(static_cast<std::uint16_t>(0));
  send_frame(fd, welcome, true);
  log(kLogInfo, std::string("agent connected on the ") +
                    (clock_ == AgentClock::kLockStep ? "lock-step" : "real") + " clock");
  return true;
}

std::uint64_t AgentServer::write_action(AgentAction action) {
  action.sequence = ++sequence_;
  channel_.action.write(action);
  channel_.action_ready.signal();
  return action.sequence;
}

bool AgentServer::reply_lockstep(int fd, std::uint64_t sequence, bool reset) {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(kReplyTimeout_ms);
  for (;;) {
    const AgentObservation obs = channel_.observation.read();
    if ((obs.action_sequence >= sequence && (!reset || !obs.placing)) || obs.mode != Mode::kAgent) {
      send_observation(fd, obs);
      episode_running_ = obs.mode == Mode::kAgent && obs.end == AgentEnd::kRunning;
      return true;
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      send_error(fd, 504, "the loop did not answer within 5 s");
      return false;
    }
    pollfd wait{channel_.observation_ready.fd(), POLLIN, 0};
    (void)::poll(&wait, 1, static_cast<int>(left.count()));
    (void)channel_.observation_ready.drain();
  }
}

void AgentServer::stream(int fd) {
  const AgentObservation obs = channel_.observation.read();
  if (sent_any_ && obs.period == sent_period_ && obs.end == last_.end && obs.mode == last_.mode &&
      obs.episode == last_.episode) {
    return;
  }
  send_observation(fd, obs);
}

void AgentServer::send_observation(int fd, const AgentObservation& obs) {
  FrameWriter frame(FrameType::kObservation);
  frame.put(obs.period)
      .put(obs.episode)
      .put(obs.action_sequence)
      .put(obs.time_s)
      .put(obs.position_m)
      .put(obs.velocity_m_s)
      .put(obs.angle_rad)
      .put(obs.reward)
      .put(obs.iteration)
      .put(obs.misses_in_row)
      .put(obs.actions)
      .put(obs.late)
      .put(obs.misses)
      .put(static_cast<std::uint8_t>(obs.end))
      .put(static_cast<std::uint8_t>(obs.mode))
      .put(static_cast<std::uint8_t>(obs.fresh ? 1 : 0))
      .put(static_cast<std::uint8_t>(obs.placing ? 1 : 0))
      .put(static_cast<std::uint32_t>(0));
  send_frame(fd, frame, clock_ == AgentClock::kLockStep);
  last_ = obs;
  sent_period_ = obs.period;
  sent_any_ = true;
}

void AgentServer::leave() {
  if (hello_) {
    log(kLogInfo, "agent left");
    if (loop_.status().mode == Mode::kAgent) {
      if (const std::uint64_t ticket = loop_.post(cmd::StopAgent{}); ticket != 0) {
        (void)loop_.wait_applied(ticket);
      }
    }
  }
  hello_ = false;
}

}  // namespace qbeam::daemon
