#include "loop/loop_handle.hpp"

#include <bit>
#include <stdexcept>
#include <thread>
#include <vector>

#include "qbeam/core/experiment.hpp"

namespace qbeam::daemon {

OwnedCommand::~OwnedCommand() {
  // NOLINTBEGIN(cppcoreguidelines-owning-memory): the pointers a command carries are owning
  if (const auto* c = std::get_if<cmd::InstallTabular>(&command_.body)) {
    delete c->controller;
  } else if (const auto* n = std::get_if<cmd::InstallNetwork>(&command_.body)) {
    delete n->controller;
  } else if (const auto* r = std::get_if<cmd::ReplaceQ>(&command_.body)) {
    delete r->q;
    delete r->visits;
  } else if (const auto* i = std::get_if<cmd::StartIdentification>(&command_.body)) {
    delete i->run;
  }
  // NOLINTEND(cppcoreguidelines-owning-memory)
}

LoopHandle::LoopHandle(ControlLoop& loop)
    : loop_(loop),
      commands_(loop.commands_.producer()),
      telemetry_(loop.telemetry_.consumer()),
      trials_(loop.trials_.consumer()),
      retired_(loop.retired_.consumer()) {
  if (loop_.attached_.exchange(true)) {
    throw std::logic_error("a control loop has one LoopHandle");
  }
}

LoopHandle::~LoopHandle() { loop_.attached_.store(false); }

std::uint64_t LoopHandle::post(OwnedCommand command) {
  const MutexLock lock(producers_);
  Command queued = command.get();
  queued.ticket = next_ticket_;
  if (!commands_.try_push(queued)) {
    return 0;  // `command` still owns what it carries, and frees it
  }
  (void)command.release();  // the loop's now
  return next_ticket_++;
}

bool LoopHandle::wait_for(const std::function<bool(const LoopStatus&)>& done,
                          std::optional<std::chrono::duration<double>> timeout) const {
  const double period_s = std::max(status().wall_period_s, 0.001);
  const auto limit = timeout.value_or(std::chrono::duration<double>(std::max(2.0, 4 * period_s)));
  const auto deadline = std::chrono::steady_clock::now() + limit;
  while (true) {
    if (done(status())) {
      return true;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

std::optional<LoopStatus> LoopHandle::wait_applied(
    std::uint64_t ticket, std::optional<std::chrono::duration<double>> timeout) const {
  std::optional<LoopStatus> seen;
  wait_for(
      [&](const LoopStatus& st) {
        if (st.applied_ticket < ticket) {
          return false;
        }
        seen = st;
        return true;
      },
      timeout);
  return seen;
}

std::size_t LoopHandle::free_retired(
    const std::function<void(std::unique_ptr<IdentificationRun>)>& identification_ended) {
  std::size_t freed = 0;
  while (auto retired = retired_.try_pop()) {
    OwnedCommand owned(*retired);
    if (const auto* i = std::get_if<cmd::StartIdentification>(&owned.get().body);
        i != nullptr && identification_ended) {
      std::unique_ptr<IdentificationRun> run(i->run);
      (void)owned.release();
      identification_ended(std::move(run));
    }
    ++freed;
  }
  return freed;
}

void LoopHandle::unpack_q(std::span<const std::uint64_t> words, Eigen::MatrixXd& q,
                          Eigen::MatrixXi& visits) const {
  const auto rows = static_cast<Eigen::Index>(space().states());
  const auto cols = static_cast<Eigen::Index>(space().actions());
  const auto cells = static_cast<std::size_t>(rows * cols);
  q.resize(rows, cols);
  visits.resize(rows, cols);
  std::size_t k = 0;
  for (Eigen::Index s = 0; s < rows; ++s) {
    for (Eigen::Index a = 0; a < cols; ++a, ++k) {
      q(s, a) = std::bit_cast<double>(words[k]);
      visits(s, a) = static_cast<int>(static_cast<std::int64_t>(words[cells + k]));
    }
  }
}

std::uint64_t LoopHandle::read_q(Eigen::MatrixXd& q, Eigen::MatrixXi& visits) const {
  std::vector<std::uint64_t> words(loop_.q_out_.size());
  const std::uint64_t version = loop_.q_out_.read(words);
  unpack_q(words, q, visits);
  return version;
}

rt::ReadOutcome LoopHandle::try_read_q(Eigen::MatrixXd& q, Eigen::MatrixXi& visits,
                                       std::uint64_t& version) const {
  if (loop_.q_out_.version() == version) {
    return rt::ReadOutcome::kUnchanged;  // the pollers' usual case: no buffer, no copy
  }
  std::vector<std::uint64_t> words(loop_.q_out_.size());
  const rt::ReadOutcome outcome = loop_.q_out_.try_read(words, version);
  if (outcome == rt::ReadOutcome::kCopied) {
    unpack_q(words, q, visits);
  }
  return outcome;
}

void install_tabular(LoopHandle& loop, TabularPolicy policy) {
  loop.post(cmd::InstallTabular{
      new TabularController(loop.space(), std::move(policy))});  // NOLINT: owned by the command
}

void install_network(LoopHandle& loop, const Mlp& network) {
  loop.post(cmd::InstallNetwork{new NetworkController(  // NOLINT: owned by the command
      make_network_controller(loop.config(), network))});
}

PolicyNetwork install_learned(LoopHandle& loop, const Eigen::MatrixXd& q,
                              const Eigen::MatrixXi& visits,
                              const std::function<bool()>& cancelled) {
  TabularPolicy policy = extract_policy(loop.space(), q, visits);
  PolicyNetwork learned =
      learn_policy_network(loop.config(), loop.space(), policy, visits, cancelled);
  install_tabular(loop, std::move(policy));
  install_network(loop, learned.network);
  return learned;
}

PolicyNetwork install_learned(LoopHandle& loop) {
  Eigen::MatrixXd q;
  Eigen::MatrixXi visits;
  loop.read_q(q, visits);
  return install_learned(loop, q, visits);
}

}  // namespace qbeam::daemon
