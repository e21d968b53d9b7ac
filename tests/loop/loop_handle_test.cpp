// The loop's other side: one handle per loop, tickets in order, and what a command carries freed
// whichever way it ends (refused by a full queue, still queued at the end, retired by the loop).
#include "loop/loop_handle.hpp"

#include <gtest/gtest.h>

#include "support/test_loop.hpp"

namespace qbeam::daemon {
namespace {

ExperimentConfig paper() {
  ExperimentConfig config;
  EXPECT_FALSE(apply_preset(config, "paper"));
  return config;
}

TEST(LoopHandle, ALoopHasOneHandle) {
  test::TestLoop loop(paper());
  ControlLoop other(paper(), std::make_unique<SimPlant>(paper(), 1));
  const LoopHandle first(other);
  EXPECT_THROW(LoopHandle second(other), std::logic_error);
}

TEST(LoopHandle, TicketsCountUpAndStatusSaysWhichWasApplied) {
  test::TestLoop loop(paper());
  const std::uint64_t a = loop->post(cmd::SetMode{Mode::kPid});
  const std::uint64_t b = loop->post(cmd::SetSetpoint{0.25});
  EXPECT_EQ(b, a + 1);
  EXPECT_LT(loop->status().applied_ticket, a);
  loop.step();
  EXPECT_EQ(loop->status().applied_ticket, b);
  EXPECT_EQ(loop->status().mode, Mode::kPid);
  EXPECT_EQ(loop->wait_applied(b, std::chrono::milliseconds(10))->setpoint_m, 0.25);
  EXPECT_FALSE(loop->wait_applied(b + 1, std::chrono::milliseconds(10)).has_value());
}

TEST(LoopHandle, WhatAFullQueueRefusesIsFreedAndWhatTheLoopRetiresComesBack) {
  test::TestLoop loop(paper());
  const auto states = loop->space().states();
  const auto actions = loop->space().actions();
  const auto table = [&] { return new Eigen::MatrixXd(Eigen::MatrixXd::Zero(states, actions)); };
  for (int i = 0; i < 255; ++i) {  // the queue holds 255
    ASSERT_NE(loop->post(cmd::SetMode{Mode::kIdle}), 0U);
  }
  // Refused: the table is freed by the command that carried it (ASan's leak check sees it).
  EXPECT_EQ(loop->post(cmd::ReplaceQ{table(), nullptr}), 0U);
  loop.step();
  for (int i = 0; i < 10; ++i) {
    ASSERT_NE(loop->post(cmd::ReplaceQ{table(), nullptr}), 0U);
  }
  loop.step();  // each replacement copies in place and retires its table
  EXPECT_EQ(loop->free_retired(), 10U);
  EXPECT_EQ(loop->free_retired(), 0U);
}

TEST(OwnedCommand, FreesWhatItCarriesUnlessReleased) {
  {
    const OwnedCommand owned(cmd::SetMode{Mode::kIdle});  // carries nothing
    EXPECT_TRUE(std::holds_alternative<cmd::SetMode>(owned.get().body));
  }
  auto* q = new Eigen::MatrixXd(2, 2);  // NOLINT(cppcoreguidelines-owning-memory)
  OwnedCommand owned(cmd::ReplaceQ{q, nullptr});
  const Command released = owned.release();
  EXPECT_EQ(std::get<cmd::ReplaceQ>(released.body).q, q);
  EXPECT_TRUE(std::holds_alternative<cmd::SetMode>(owned.get().body));  // empty now
  const OwnedCommand again(released);                                   // frees q at scope end
}

}  // namespace
}  // namespace qbeam::daemon
