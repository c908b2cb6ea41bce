// The executor's command gate (loop::CommandGate): only the run's estimator
// commands a robot; a second source is refused, reported, and stops the robot
// while it conflicts; a restarted estimator takes over once the old one is silent.
#include <gtest/gtest.h>

#include "formation/loop/command_gate.h"

namespace formation::loop {
namespace {

constexpr double kHold = 0.075;    // 3 Tc at Tc = 25 ms
constexpr double kRelease = 1.0;   // [s] a conflicting source silent this long ends the stop

CommandGate::Writer writer_in(std::uint8_t participant, std::uint8_t entity = 1) {
  CommandGate::Writer w{};
  w[0] = participant;
  w[15] = entity;
  return w;
}
CommandGate::Participant participant(std::uint8_t id) { return CommandGate::participant_of(writer_in(id)); }
/// A gate that has heard these participants write the estimator's health topic.
CommandGate gate_hearing(std::initializer_list<std::uint8_t> ids) {
  CommandGate gate(kHold, kRelease);
  for (const auto id : ids) gate.heard(participant(id));
  return gate;
}

TEST(CommandGate, PassesTheOneClaimantsCommands) {
  auto gate = gate_hearing({1});

  const auto d = gate.offer(writer_in(1), {participant(1)}, 0.0);

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kPass);
  EXPECT_FALSE(d.new_source);
  EXPECT_FALSE(gate.stopped(0.0));
}

TEST(CommandGate, RefusesEveryCommandBeforeAnyoneClaimsTheEstimator) {
  CommandGate gate(kHold, kRelease);

  const auto d = gate.offer(writer_in(1), {}, 0.0);

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kForeign);
  EXPECT_FALSE(gate.pinned().has_value());
}

TEST(CommandGate, RefusesAStrangerAndReportsItOnce) {
  auto gate = gate_hearing({1});
  gate.offer(writer_in(1), {participant(1)}, 0.0);

  const auto first = gate.offer(writer_in(9), {participant(1)}, 0.2);
  const auto second = gate.offer(writer_in(9), {participant(1)}, 0.3);

  EXPECT_EQ(first.outcome, CommandGate::Outcome::kForeign);
  EXPECT_TRUE(first.new_source);
  EXPECT_EQ(second.outcome, CommandGate::Outcome::kForeign);
  EXPECT_FALSE(second.new_source);
}

TEST(CommandGate, AStrangerCommandingBesideTheEstimatorStopsTheRobot) {
  auto gate = gate_hearing({1});
  gate.offer(writer_in(1), {participant(1)}, 1.000);

  const auto d = gate.offer(writer_in(9), {participant(1)}, 1.010);

  EXPECT_TRUE(d.conflict_started);
  EXPECT_TRUE(gate.stopped(1.010));
  EXPECT_TRUE(gate.stopped(1.010 + kRelease - 1e-6));
  EXPECT_EQ(gate.conflicts(), 1u);
}

TEST(CommandGate, TheStopLastsUntilTheStrangerIsSilentForTheRelease) {
  auto gate = gate_hearing({1});
  for (int k = 0; k < 10; ++k) {
    const double t = 0.025 * k;
    gate.offer(writer_in(1), {participant(1)}, t);
    gate.offer(writer_in(9), {participant(1)}, t + 0.001);
  }
  const double last_stranger = 0.025 * 9 + 0.001;

  EXPECT_TRUE(gate.stopped(last_stranger + kRelease - 1e-6));
  EXPECT_FALSE(gate.stopped(last_stranger + kRelease + 1e-6));
  EXPECT_EQ(gate.conflicts(), 1u);  // one conflict, extended
}

TEST(CommandGate, AStrangerAloneIsRefusedWithoutAConflict) {
  auto gate = gate_hearing({1});
  gate.offer(writer_in(1), {participant(1)}, 0.0);

  const auto d = gate.offer(writer_in(9), {participant(1)}, 1.0);  // the estimator silent for 1 s

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kForeign);
  EXPECT_FALSE(d.conflict_started);
  EXPECT_FALSE(gate.stopped(1.0));
}

TEST(CommandGate, ARestartedEstimatorTakesOverOnceTheOldOneIsSilent) {
  auto gate = gate_hearing({1, 2});
  gate.offer(writer_in(1), {participant(1)}, 8.0);  // then killed
  // Its lease has not expired: both participants claim the estimator's topic.
  const CommandGate::Claimants both{participant(1), participant(2)};

  const auto d = gate.offer(writer_in(2), both, 9.0);

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kPass);
  EXPECT_TRUE(d.repinned);
  EXPECT_FALSE(d.ambiguous);  // the old one's lease, not a second source
  EXPECT_EQ(gate.pinned(), participant(2));
}

TEST(CommandGate, AfterARestartTheOldClaimantIsNoAlarm) {
  auto gate = gate_hearing({1, 2});
  gate.offer(writer_in(1), {participant(1)}, 8.0);
  const CommandGate::Claimants both{participant(1), participant(2)};
  gate.offer(writer_in(2), both, 9.0);  // the restart takes over

  const auto d = gate.offer(writer_in(2), both, 9.01);  // the old lease still runs

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kPass);
  EXPECT_FALSE(d.ambiguous);
}

TEST(CommandGate, ANewClaimantWhileTheEstimatorCommandsIsAConflictNotATakeover) {
  auto gate = gate_hearing({1, 2});
  gate.offer(writer_in(1), {participant(1)}, 8.0);

  const auto d = gate.offer(writer_in(2), {participant(1), participant(2)}, 8.01);

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kForeign);
  EXPECT_TRUE(d.conflict_started);
  EXPECT_TRUE(d.ambiguous);
  EXPECT_EQ(gate.pinned(), participant(1));
}

TEST(CommandGate, TwoClaimantsAtTheStartPinNobody) {
  auto gate = gate_hearing({1, 2});

  const auto a = gate.offer(writer_in(1), {participant(1), participant(2)}, 0.0);
  const auto b = gate.offer(writer_in(2), {participant(1), participant(2)}, 0.001);

  EXPECT_EQ(a.outcome, CommandGate::Outcome::kForeign);
  EXPECT_EQ(b.outcome, CommandGate::Outcome::kForeign);
  EXPECT_TRUE(a.ambiguous);
  EXPECT_FALSE(b.ambiguous);  // reported once
  EXPECT_FALSE(gate.pinned().has_value());
}

TEST(CommandGate, AnotherWriterOfThePinnedParticipantPasses) {
  auto gate = gate_hearing({1});
  gate.offer(writer_in(1, 1), {participant(1)}, 0.0);

  const auto d = gate.offer(writer_in(1, 7), {participant(1)}, 0.01);  // the estimator's writer of another topic

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kPass);
}

TEST(CommandGate, AParticipantMatchedButNeverHeardClaimsNothing) {
  // Participant 1: an estimator restarted before it was ready, its lease not
  // expired; participant 2, its successor, has announced itself.
  auto gate = gate_hearing({2});

  const auto d = gate.offer(writer_in(2), {participant(1), participant(2)}, 0.0);

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kPass);
  EXPECT_FALSE(d.ambiguous);
  EXPECT_EQ(gate.pinned(), participant(2));
}

TEST(CommandGate, TheEstimatorsCommandsBeforeItsAnnouncementAreRefusedWithoutAnAlarm) {
  CommandGate gate(kHold, kRelease);

  const auto early = gate.offer(writer_in(1), {participant(1)}, 0.0);
  gate.heard(participant(1));
  const auto later = gate.offer(writer_in(1), {participant(1)}, 0.01);

  EXPECT_EQ(early.outcome, CommandGate::Outcome::kForeign);
  EXPECT_FALSE(early.new_source);
  EXPECT_EQ(later.outcome, CommandGate::Outcome::kPass);
}

TEST(CommandGate, ARestartedEstimatorNotYetHeardTakesOverOnceTheOldOneIsSilent) {
  auto gate = gate_hearing({1});
  gate.offer(writer_in(1), {participant(1)}, 8.0);  // then killed

  const auto d = gate.offer(writer_in(2), {participant(1), participant(2)}, 9.0);

  EXPECT_EQ(d.outcome, CommandGate::Outcome::kPass);
  EXPECT_TRUE(d.repinned);
  EXPECT_FALSE(d.new_source);
}

}  // namespace
}  // namespace formation::loop
