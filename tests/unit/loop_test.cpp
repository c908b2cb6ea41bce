// The leader's loop (formation::loop) without DDS: the tracker bank's
// standing, fusion and hold rules, the measurement pairing, a robot's command
// rule, the geometric camera and the keyed draws.

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "formation/core/keyed_noise.h"
#include "formation/core/model.h"
#include "formation/loop/camera.h"
#include "formation/loop/command_hold.h"
#include "formation/loop/leader_loop.h"
#include "formation/loop/liveness.h"
#include "formation/loop/pairing.h"
#include "formation/loop/plant.h"
#include "test_support.h"

namespace formation {
namespace {

using loop::LoopEvent;

loop::LoopConfig paper_loop(bool delay_aware = false) {
  loop::LoopConfig c;
  c.ekf = test::paper_ekf_params();
  c.p0 = Eigen::Vector3d(0.01, 0.011, 0.011).asDiagonal();
  c.controller = {0.1, 6.0, 6.0};
  c.delay_aware = delay_aware;
  c.history = 100;
  return c;
}

/// A leader on a circle and one follower driven by the loop, measured without noise.
struct World {
  double d = 0.1, tc = 0.01;
  core::Pose leader{0.0, 0.0, 0.0};
  core::Pose follower = core::follower_pose(core::Pose{0.0, 0.0, 0.0}, core::State(0.3, 2.356, 0.0), 0.1);
  core::Velocity ul = core::Velocity(0.3, 0.39269908169872414);
  loop::GeometricCamera camera{0.1, loop::CameraNoise{}, 1};

  /// What a perfect camera pair gives at step k.
  core::Output measure(std::size_t k) const {
    const loop::LeaderSighting s = camera.leader_sees(leader, follower, 1, k);
    return core::output_from_view_angles(s.psi, s.xi, camera.follower_sees(follower, leader, 1, k));
  }
  core::State truth() const { return core::relative_state(leader, follower, d); }
  bool leader_stands = false;  ///< its executor dead: the leader's robot stopped, whatever u_L says
  void move(const core::Velocity& uf) {
    if (!leader_stands) leader = core::unicycle_step(leader, ul, tc);
    follower = core::unicycle_step(follower, uf, tc);
  }
};

struct LoopRun {
  World w;
  loop::LeaderLoop loop;
  std::vector<loop::FollowerInputs> in{1};
  std::vector<loop::FollowerStep> out;
  std::vector<LoopEvent> events;
  loop::LeaderMotion leader;  ///< what the loop is told of the leader's robot
  std::size_t k = 0;

  explicit LoopRun(const loop::LoopConfig& c, const core::State& s0 = core::State(0.3, 2.356, 0.0))
      : loop(c, {s0}, {0, 0}) {
    in[0].desired = core::Setpoint(0.3, 2.356);
  }
  /// One cycle: measured (or not), silent (or not); the follower moves with the command.
  const loop::FollowerStep& step(bool measured = true, loop::Silence silence = loop::Silence::kNone) {
    const core::Velocity ul = loop.leader_command(k, w.ul, events);
    in[0].measured = {};
    if (measured) in[0].measured.newest = w.measure(k);
    in[0].truth = w.truth();
    in[0].silence = silence;
    loop.step(k, ul, leader, in, out, events);
    w.move(out[0].command);
    ++k;
    return out[0];
  }
  bool saw(LoopEvent::Kind kind) const {
    for (const auto& e : events)
      if (e.kind == kind) return true;
    return false;
  }
};

TEST(LeaderLoop, KeepsAFollowerInFormationFromExactMeasurements) {
  LoopRun run(paper_loop());
  for (int i = 0; i < 500; ++i) run.step();
  EXPECT_NEAR(run.w.truth()(0), 0.3, 1e-3);
  EXPECT_NEAR(run.out[0].estimate(0), run.w.truth()(0), 1e-3);
  EXPECT_TRUE(run.out[0].observable);  // on a curve
  EXPECT_TRUE(run.out[0].nees.has_value());
}

TEST(LeaderLoop, ASilentFollowerIsLostAndToldToStop) {
  LoopRun run(paper_loop());
  for (int i = 0; i < 10; ++i) run.step();
  const loop::FollowerStep& s = run.step(false, loop::Silence::kCamera);
  EXPECT_TRUE(run.saw(LoopEvent::Kind::kLost));
  EXPECT_TRUE(s.lost);
  EXPECT_EQ(s.command, core::Velocity::Zero());
}

TEST(LeaderLoop, AHeldFollowerIsToldToStopAndReportedOnce) {
  LoopRun run(paper_loop());
  for (int i = 0; i < 100; ++i) run.step();
  run.events.clear();
  run.in[0].held = loop::Silence::kLeaderInput;

  for (int i = 0; i < 3; ++i) run.step();

  EXPECT_EQ(run.out[0].command, core::Velocity::Zero());
  EXPECT_TRUE(run.out[0].held);
  EXPECT_FALSE(run.out[0].lost);
  ASSERT_EQ(run.events.size(), 1u);
  EXPECT_EQ(run.events[0].kind, LoopEvent::Kind::kHeld);
  EXPECT_EQ(run.events[0].why, loop::Silence::kLeaderInput);
  EXPECT_EQ(run.events[0].step, 100u);
}

TEST(LeaderLoop, AHoldEndsWhenTheStreamIsHeardAndTheLawDrivesAgain) {
  LoopRun run(paper_loop());
  for (int i = 0; i < 100; ++i) run.step();
  run.in[0].held = loop::Silence::kLeaderInput;
  for (int i = 0; i < 5; ++i) run.step(false);
  run.events.clear();
  run.in[0].held = loop::Silence::kNone;

  const loop::FollowerStep& s = run.step();

  ASSERT_EQ(run.events.size(), 1u);
  EXPECT_EQ(run.events[0].kind, LoopEvent::Kind::kResumed);
  EXPECT_EQ(run.events[0].why, loop::Silence::kLeaderInput);
  EXPECT_FALSE(s.held);
  EXPECT_GT(s.command(0), 0.0);  // the leader moves on: so does the follower
}

TEST(LeaderLoop, AHeldFollowerLostIsReportedLostNotResumed) {
  LoopRun run(paper_loop());
  for (int i = 0; i < 100; ++i) run.step();
  run.in[0].held = loop::Silence::kLeaderInput;
  run.step(false);
  run.events.clear();

  const loop::FollowerStep& s = run.step(false, loop::Silence::kLeaderInput);

  ASSERT_EQ(run.events.size(), 1u);
  EXPECT_EQ(run.events[0].kind, LoopEvent::Kind::kLost);
  EXPECT_TRUE(s.lost);
  EXPECT_FALSE(s.held);
}

TEST(LeaderLoop, ALeaderWhosePosesStoppedIsPredictedStandingFromItsLastPose) {
  LoopRun run(paper_loop(true));
  for (int i = 0; i < 200; ++i) run.step();
  const std::size_t last_pose = run.k - 1;
  run.w.leader_stands = true;  // its executor dies: the robot stops, u_L goes on
  for (int i = 0; i < 25; ++i) run.step(false, loop::Silence::kCamera);  // not yet noticed
  run.leader.stood_from = last_pose + 1;
  run.events.clear();

  for (int i = 0; i < 50; ++i) run.step(false, loop::Silence::kLeaderExecutor);

  // Unmeasured for 0.75 s: only the redone prediction keeps the range
  // (predicted on u_L it would be off by about v_L x 0.75 s).
  EXPECT_NEAR(run.loop.filter(0).state()(0), run.w.truth()(0), 2e-3);
  EXPECT_TRUE(run.out[0].lost);
}

TEST(LeaderLoop, ALeaderExecutorSilenceReportsWhereTheFilterWasRedoneFrom) {
  LoopRun run(paper_loop(true));
  for (int i = 0; i < 50; ++i) run.step();
  run.leader.stood_from = 40;
  run.events.clear();

  run.step(false, loop::Silence::kLeaderExecutor);

  ASSERT_TRUE(run.saw(LoopEvent::Kind::kLost));
  EXPECT_EQ(run.events.front().why, loop::Silence::kLeaderExecutor);
  EXPECT_EQ(run.events.front().repredicted_from, std::optional<std::size_t>(40));
  EXPECT_TRUE(run.events.front().whole);
}

TEST(LeaderLoop, BackFromLostKeepsTheRangeAndTakesTheAnglesFromTheFreshMeasurement) {
  LoopRun run(paper_loop());
  for (int i = 0; i < 10; ++i) run.step();
  for (int i = 0; i < 5; ++i) run.step(false, loop::Silence::kCamera);
  const double range = run.loop.filter(0).state()(0);
  run.events.clear();
  run.step(true);
  ASSERT_TRUE(run.saw(LoopEvent::Kind::kBack));
  EXPECT_NEAR(run.events.back().range, range, 1e-12);
  EXPECT_FALSE(run.out[0].lost);
  EXPECT_TRUE(run.out[0].measured);
  EXPECT_EQ(run.out[0].command, core::Velocity::Zero());  // settling: it stands
}

TEST(LeaderLoop, AFollowerBackSettlesOnACurveAndIsDrivenAgain) {
  LoopRun run(paper_loop());
  for (int i = 0; i < 10; ++i) run.step();
  run.step(false, loop::Silence::kCamera);
  run.events.clear();
  int steps = 0;
  while (!run.saw(LoopEvent::Kind::kSettled) && !run.saw(LoopEvent::Kind::kSettleTimedOut) && steps < 200) {
    run.step();
    ++steps;
  }
  EXPECT_TRUE(run.saw(LoopEvent::Kind::kSettled));
  EXPECT_NE(run.step().command, core::Velocity::Zero());
}

TEST(LeaderLoop, AnExecutorsDeathIsRepredictedWithTheRobotStoppedFromItsLastPose) {
  LoopRun run(paper_loop());
  for (int i = 0; i < 20; ++i) run.step();
  run.in[0].last_pose_step = 15;
  run.events.clear();
  run.step(false, loop::Silence::kExecutor);
  ASSERT_TRUE(run.saw(LoopEvent::Kind::kLost));
  EXPECT_EQ(run.events.back().why, loop::Silence::kExecutor);
  ASSERT_TRUE(run.events.back().repredicted_from.has_value());
  EXPECT_EQ(*run.events.back().repredicted_from, 16u);
  EXPECT_TRUE(run.events.back().whole);
  EXPECT_GT(run.loop.filter(0).stats().replayed_steps, 0u);
}

TEST(LeaderLoop, TheDelayAwareLoopFusesALateMeasurementAtTheStepItWasTaken) {
  LoopRun run(paper_loop(true));
  std::vector<core::Output> taken;
  for (int i = 0; i < 10; ++i) {
    taken.push_back(run.w.measure(run.k));
    run.step(false);
  }
  run.in[0].measured = {};
  const core::Velocity ul = run.loop.leader_command(run.k, run.w.ul, run.events);
  run.in[0].measured.by_step = {{5, taken[5]}};
  run.loop.step(run.k, ul, {}, run.in, run.out, run.events);
  EXPECT_EQ(run.loop.filter(0).stats().late, 1u);
  EXPECT_TRUE(run.out[0].measured);
}

TEST(LeaderLoop, AMeasurementOlderThanTheHistoryIsCountedTooOld) {
  loop::LoopConfig c = paper_loop(true);
  c.history = 3;
  LoopRun run(c);
  for (int i = 0; i < 10; ++i) run.step(false);
  const core::Velocity ul = run.loop.leader_command(run.k, run.w.ul, run.events);
  run.in[0].measured = {};
  run.in[0].measured.by_step = {{1, run.w.measure(1)}};
  run.loop.step(run.k, ul, {}, run.in, run.out, run.events);
  EXPECT_EQ(run.loop.too_old(), 1u);
}

TEST(LeaderLoop, AfterAJoinTheLeaderHoldsUntilEveryFollowerIsTracked) {
  LoopRun run(paper_loop());
  run.k = 100;
  run.loop.join(100, {core::Setpoint(0.3, 2.356)});
  EXPECT_EQ(run.loop.leader_command(100, run.w.ul, run.events), core::Velocity::Zero());
  run.in[0].measured = {};
  run.loop.step(100, core::Velocity::Zero(), {}, run.in, run.out, run.events);
  ++run.k;
  run.w.ul = core::Velocity::Zero();
  run.step(true);  // back: tracked again
  run.events.clear();
  run.w.ul = core::Velocity(0.3, 0.0);
  EXPECT_EQ(run.loop.leader_command(run.k, run.w.ul, run.events), run.w.ul);
  EXPECT_TRUE(run.saw(LoopEvent::Kind::kLeaderResumes));
}

TEST(LeaderLoop, ACovarianceNoLongerPositiveDefiniteRestartsTheFilterWithP0) {
  loop::LoopConfig c = paper_loop();
  c.ekf.q = -1e4 * Eigen::Matrix3d::Identity();  // numerics that break P: its time update makes it indefinite
  LoopRun run(c);
  run.step(false);
  ASSERT_TRUE(run.saw(LoopEvent::Kind::kCovarianceReset));
  EXPECT_TRUE(run.loop.filter(0).filter().covariance_ok());
  EXPECT_TRUE(run.loop.filter(0).covariance().isApprox(c.p0, 1e-12));
  EXPECT_EQ(run.loop.filter(0).step(), 1u);
}

TEST(RemoteOutlook, AFollowerIsAsItsHostLastPublishedIt) {
  loop::RemoteOutlook remote(test::paper_ekf_params(), 2, 0.25);
  const Eigen::Matrix3d p = Eigen::Vector3d(4e-4, 1e-4, 1e-4).asDiagonal();

  remote.heard(1, 10, core::State(0.3, 2.0, 0.5), p, core::Setpoint(0.3, 2.4), true);
  remote.heard(1, 9, core::State(9.0, 2.0, 0.5), p, core::Setpoint(0.3, 2.4), true);  // older: ignored
  const std::vector<loop::FollowerOutlook> o = remote.at(11);

  ASSERT_EQ(o.size(), 2u);
  EXPECT_FALSE(o[0].driven);  // never heard
  EXPECT_TRUE(o[1].driven);
  EXPECT_DOUBLE_EQ(o[1].filter->state()(0), 0.3);
  EXPECT_TRUE(o[1].filter->covariance().isApprox(p, 1e-15));
  EXPECT_DOUBLE_EQ(o[1].desired(1), 2.4);
}

TEST(RemoteOutlook, AnEstimateOlderThanTheLostTimeoutDoesNotCount) {
  loop::RemoteOutlook remote(test::paper_ekf_params(), 1, 0.25);  // 25 steps of 10 ms
  remote.heard(0, 10, core::State(0.3, 2.0, 0.5), Eigen::Matrix3d::Identity() * 1e-4, core::Setpoint(0.3, 2.4), true);

  EXPECT_TRUE(remote.at(35)[0].driven);
  EXPECT_FALSE(remote.at(36)[0].driven);
}

TEST(RemoteOutlook, AFollowerItsHostDoesNotDriveDoesNotCount) {
  loop::RemoteOutlook remote(test::paper_ekf_params(), 1, 0.25);
  remote.heard(0, 10, core::State(0.3, 2.0, 0.5), Eigen::Matrix3d::Identity() * 1e-4, core::Setpoint(0.3, 2.4), false);

  EXPECT_FALSE(remote.at(11)[0].driven);
}

TEST(LeaderLoop, TheSameInputsGiveTheSameOutputsToTheBit) {
  LoopRun a(paper_loop()), b(paper_loop());
  for (int i = 0; i < 300; ++i) {
    const auto& sa = a.step();
    const auto& sb = b.step();
    ASSERT_EQ(sa.estimate, sb.estimate);
    ASSERT_EQ(sa.command, sb.command);
    ASSERT_EQ(sa.det_j, sb.det_j);
  }
}

TEST(MeasurementPairing, NewestRulePairsOnceBothHalvesHaveComeSinceTheLastPair) {
  loop::MeasurementPairing p(loop::MeasurementPairing::Rule::kNewest);
  p.leader_half(1, 0.1, 0.2);
  EXPECT_FALSE(p.take(1).newest);  // eta not in yet
  p.follower_half(1, 0.3);
  const auto y = p.take(1).newest;
  ASSERT_TRUE(y);
  EXPECT_DOUBLE_EQ((*y)(0), 0.1);
  EXPECT_FALSE(p.take(2).newest);  // never taken twice
}

TEST(MeasurementPairing, NewestRuleKeepsAHalfUntilItsPartnerComes) {
  loop::MeasurementPairing p(loop::MeasurementPairing::Rule::kNewest);
  p.leader_half(1, 0.1, 0.2);
  p.follower_half(1, 0.3);
  p.take(1);
  p.leader_half(2, 0.4, 0.5);
  EXPECT_FALSE(p.take(2).newest);
  p.follower_half(4, 0.6);
  const auto y = p.take(4).newest;
  ASSERT_TRUE(y);
  EXPECT_DOUBLE_EQ((*y)(0), 0.4);
  EXPECT_EQ(p.stale(), 0u);
  p.follower_half(3, 0.7);  // older than the one held
  EXPECT_EQ(p.stale(), 1u);
}

TEST(MeasurementPairing, ByStepPairsTheHalvesOfOneStepWhateverTheirOrder) {
  loop::MeasurementPairing p(loop::MeasurementPairing::Rule::kByStep, 10);
  p.follower_half(3, 0.3);
  p.leader_half(4, 0.4, 0.5);
  p.leader_half(3, 0.1, 0.2);
  const auto t = p.take(5);
  ASSERT_EQ(t.by_step.size(), 1u);
  EXPECT_EQ(t.by_step[0].first, 3u);
  EXPECT_DOUBLE_EQ(t.by_step[0].second(1), core::output_from_view_angles(0.1, 0.2, 0.3)(1));
}

TEST(MeasurementPairing, ByStepCountsAHalfWhosePartnerNeverCame) {
  loop::MeasurementPairing p(loop::MeasurementPairing::Rule::kByStep, 5);
  p.leader_half(1, 0.1, 0.2);
  EXPECT_TRUE(p.take(6).by_step.empty());
  EXPECT_EQ(p.unpaired(), 0u);
  p.take(7);
  EXPECT_EQ(p.unpaired(), 1u);
}

TEST(CommandHold, AppliesEachStepsCommandOverItsStep) {
  loop::CommandHold h(1.0, 2.0, 0.03);
  h.offer(0, {0.1, 0.2}, 0.001);
  const auto a = h.for_step(0, 0.01);
  EXPECT_EQ(a.u, core::Velocity(0.1, 0.2));
  EXPECT_TRUE(a.on_time);
}

TEST(CommandHold, ALateCommandActsFromTheNextStepInsteadOfBeingRefused) {
  loop::CommandHold h(1.0, 2.0, 0.1);
  h.offer(0, {0.1, 0.0}, 0.0);
  h.for_step(0, 0.01);
  const auto held = h.for_step(1, 0.02);  // command 1 not in: 0 holds
  EXPECT_EQ(held.u, core::Velocity(0.1, 0.0));
  EXPECT_FALSE(held.on_time);
  EXPECT_EQ(h.offer(1, {0.2, 0.0}, 0.025), loop::CommandHold::Offer::kAccepted);
  EXPECT_EQ(h.for_step(2, 0.03).u, core::Velocity(0.2, 0.0));
}

TEST(CommandHold, ARestartDropsTheCommandInForceAndTheOlderPendingOnes) {
  loop::CommandHold h(1.0, 2.0, 10.0);
  h.offer(0, {0.3, 0.1}, 0.0);
  h.for_step(0, 0.01);
  h.offer(3, {0.2, 0.0}, 0.03);  // sent while its executor was down
  h.offer(5, {0.5, 0.0}, 0.05);
  h.restart(5, 0.05);
  EXPECT_EQ(h.for_step(4, 0.05).u, core::Velocity::Zero());  // nothing in force: it stands
  EXPECT_EQ(h.for_step(5, 0.06).u, core::Velocity(0.5, 0.0));
  EXPECT_EQ(h.offer(4, {0.4, 0.0}, 0.06), loop::CommandHold::Offer::kStale);
}

TEST(CommandHold, ACommandOvertakenByANewerOneIsRefusedAsStale) {
  loop::CommandHold h(1.0, 2.0, 0.1);
  h.offer(5, {0.5, 0.0}, 0.0);
  EXPECT_EQ(h.offer(4, {0.4, 0.0}, 0.0), loop::CommandHold::Offer::kStale);
  EXPECT_EQ(h.offer(5, {0.4, 0.0}, 0.0), loop::CommandHold::Offer::kDuplicate);
  EXPECT_EQ(h.offer(6, {NAN, 0.0}, 0.0), loop::CommandHold::Offer::kInvalid);
  EXPECT_EQ(h.refused(), 3u);
}

TEST(CommandHold, ACommandBeyondTheLimitsIsSaturatedAndCounted) {
  loop::CommandHold h(0.7, 3.14, 0.1);
  h.offer(0, {6.9, -80.0}, 0.0);
  const auto a = h.for_step(0, 0.01);
  EXPECT_EQ(a.u, core::Velocity(0.7, -3.14));
  EXPECT_TRUE(a.saturated);
  EXPECT_EQ(h.saturated_steps(), 1u);
}

TEST(CommandHold, TheWatchdogStopsARobotLeftWithoutCommands) {
  loop::CommandHold h(1.0, 2.0, 0.03);
  h.offer(0, {0.3, 0.0}, 0.0);
  EXPECT_FALSE(h.for_step(0, 0.01).stopped);
  EXPECT_FALSE(h.for_step(2, 0.03).stopped);
  const auto a = h.for_step(3, 0.04);
  EXPECT_TRUE(a.stopped);
  EXPECT_EQ(a.u, core::Velocity::Zero());
  EXPECT_EQ(h.watchdog_stops(), 1u);
}

TEST(Liveness, ASilentExecutorComesBeforeASilentCamera) {
  loop::Liveness l(1, 0.1);
  l.pose(1, 3, 0.03);
  EXPECT_EQ(l.of(1, 0.05), loop::Silence::kNone);
  EXPECT_EQ(l.of(1, 0.2), loop::Silence::kExecutor);
  EXPECT_EQ(l.last_pose_step(1), 3u);
}

TEST(Liveness, ASilentLeaderExecutorSilencesEveryFollowerAndSaysSinceWhen) {
  loop::Liveness l(2, 0.1);
  l.pose(0, 3, 0.03);
  for (std::uint32_t r : {1u, 2u}) l.pose(r, 20, 0.2);
  for (std::uint32_t c : {0u, 1u, 2u}) l.frame(c, 0.2);

  EXPECT_EQ(l.of(1, 0.2), loop::Silence::kLeaderExecutor);
  EXPECT_EQ(l.of(2, 0.2), loop::Silence::kLeaderExecutor);
  EXPECT_EQ(l.stood_from(0, 0.2), std::optional<std::size_t>(4));
  EXPECT_EQ(l.stood_from(0, 0.1), std::nullopt);  // not yet longer than lost_timeout
  EXPECT_EQ(l.stood_from(1, 0.2), std::nullopt);
}

TEST(Liveness, ALeaderNeverHeardFromIsNotWatched) {
  loop::Liveness l(1, 0.1);
  l.pose(1, 20, 0.2);
  l.frame(0, 0.2);
  l.frame(1, 0.2);

  EXPECT_EQ(l.of(1, 0.2), loop::Silence::kNone);
  EXPECT_EQ(l.stood_from(0, 0.2), std::nullopt);
}

TEST(Liveness, ACameraHeardAgainAfterTheTimeoutIsReported) {
  loop::Liveness l(1, 0.1);
  EXPECT_FALSE(l.frame(0, 0.05));
  EXPECT_EQ(l.of(1, 0.12), loop::Silence::kCamera);  // follower 1's camera never heard
  EXPECT_TRUE(l.frame(0, 0.3));
}

TEST(Liveness, AWatchedLeaderInputThatStopsSilencesTheFollower) {
  loop::Liveness l(1, 0.1);
  l.watch_leader_input({0.03, std::nullopt});
  l.frame(0, 0.3);
  l.frame(1, 0.3);
  l.leader_input(0.15);

  EXPECT_EQ(l.of(1, 0.2), loop::Silence::kNone);
  EXPECT_EQ(l.of(1, 0.3), loop::Silence::kLeaderInput);
}

TEST(Liveness, AWatchedLeaderInputSilentForTheHoldTimeoutHoldsTheFollower) {
  loop::Liveness l(1, 0.25);
  l.watch_leader_input({0.03, std::nullopt});
  l.frame(0, 0.106);
  l.leader_input(0.101);

  EXPECT_EQ(l.held_by(0.131), loop::Silence::kNone);  // 30 ms: not longer than the timeout
  EXPECT_EQ(l.held_by(0.132), loop::Silence::kLeaderInput);
  EXPECT_EQ(l.of(1, 0.132), loop::Silence::kNone);  // held, not lost
}

TEST(Liveness, ASilentLeaderCameraDoesNotHoldTheFollowerWithoutItsTimeout) {
  loop::Liveness l(1, 0.25);
  l.watch_leader_input({0.03, std::nullopt});
  l.frame(0, 0.10);
  l.leader_input(0.2);

  EXPECT_EQ(l.held_by(0.2), loop::Silence::kNone);
}

TEST(Liveness, ALeaderCameraSilentForItsHoldTimeoutHoldsTheFollower) {
  loop::Liveness l(1, 0.25);
  l.watch_leader_input({std::nullopt, 0.03});
  l.frame(0, 0.101);
  l.leader_input(0.2);

  EXPECT_EQ(l.held_by(0.131), loop::Silence::kNone);  // 30 ms: not longer than the timeout
  EXPECT_EQ(l.held_by(0.132), loop::Silence::kLeaderCamera);
  EXPECT_EQ(l.of(1, 0.132), loop::Silence::kNone);  // held, not lost
}

TEST(Liveness, AHoldForTheLeaderCameraEndsWhenItsFramesComeAgain) {
  loop::Liveness l(1, 0.25);
  l.watch_leader_input({std::nullopt, 0.03});
  l.frame(0, 0.10);
  l.leader_input(0.2);
  EXPECT_EQ(l.held_by(0.2), loop::Silence::kLeaderCamera);

  l.frame(0, 0.2);

  EXPECT_EQ(l.held_by(0.2), loop::Silence::kNone);
}

TEST(Liveness, BothStreamsSilentTheHoldNamesTheLeaderCamera) {
  loop::Liveness l(1, 0.25);
  l.watch_leader_input({0.03, 0.03});
  l.frame(0, 0.10);
  l.leader_input(0.10);

  EXPECT_EQ(l.held_by(0.2), loop::Silence::kLeaderCamera);
}

TEST(Liveness, TheHoldTimeoutsAreGivenByTheHoldTheyAreFor) {
  const loop::HoldTimeouts holds{0.03, 0.05};

  EXPECT_EQ(holds.of(loop::Silence::kLeaderInput), std::optional<double>(0.03));
  EXPECT_EQ(holds.of(loop::Silence::kLeaderCamera), std::optional<double>(0.05));
  EXPECT_EQ(holds.of(loop::Silence::kCamera), std::nullopt);
}

TEST(Liveness, AHeldFollowerIsNoLongerHeldOnceTheInputIsHeard) {
  loop::Liveness l(1, 0.25);
  l.watch_leader_input({0.03, std::nullopt});
  l.leader_input(0.10);
  EXPECT_EQ(l.held_by(0.2), loop::Silence::kLeaderInput);

  l.leader_input(0.2);

  EXPECT_EQ(l.held_by(0.2), loop::Silence::kNone);
}

TEST(Liveness, CentralizedNothingIsHeld) {
  loop::Liveness l(1, 0.25);

  EXPECT_EQ(l.held_by(10.0), loop::Silence::kNone);
}

TEST(Liveness, WithoutAHoldTimeoutASilentInputOnlyLosesTheFollower) {
  loop::Liveness l(1, 0.25);
  l.watch_leader_input({});
  l.frame(0, 0.3);
  l.frame(1, 0.3);
  l.leader_input(0.0);

  EXPECT_EQ(l.held_by(0.2), loop::Silence::kNone);
  EXPECT_EQ(l.of(1, 0.3), loop::Silence::kLeaderInput);
}

TEST(Liveness, TheLeaderInputIsNotWatchedUnlessAsked) {
  loop::Liveness l(1, 0.1);
  l.frame(0, 0.3);
  l.frame(1, 0.3);

  EXPECT_EQ(l.of(1, 0.3), loop::Silence::kNone);
}

TEST(KeyedNoise, TheSameKeyGivesTheSameDrawWhateverCameBefore) {
  core::NoiseKey k;
  k.seed = 7;
  k.trial = 2;
  k.robot = 1;
  k.step = 123;
  const double a = core::keyed_normal(k);
  core::NoiseKey other = k;
  other.step = 124;
  core::keyed_normal(other);
  EXPECT_EQ(core::keyed_normal(k), a);
  EXPECT_NE(core::keyed_normal(other), a);
  other = k;
  other.stream = core::NoiseStream::kFollowerCamera;
  EXPECT_NE(core::keyed_normal(other), a);
}

TEST(KeyedNoise, NormalDrawsHaveZeroMeanAndUnitVariance) {
  core::NoiseKey k;
  double sum = 0.0, sq = 0.0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    k.step = static_cast<std::uint64_t>(i);
    const auto [a, b] = core::keyed_normal_pair(k);
    sum += a + b;
    sq += a * a + b * b;
  }
  const double mean = sum / (2 * n), var = sq / (2 * n) - mean * mean;
  EXPECT_NEAR(mean, 0.0, 5.0 / std::sqrt(2.0 * n));
  EXPECT_NEAR(var, 1.0, 0.01);
}

TEST(KeyedNoise, NormalDrawsHaveGaussianTailsAndIndependentPairs) {
  // The ziggurat's tail and wedge paths, not only its fast one: P(|z| > 2) = 4.550 %, P(|z| > 3) = 0.270 %.
  core::NoiseKey k;
  k.stream = core::NoiseStream::kPlant;
  const int n = 400000;
  int beyond2 = 0, beyond3 = 0;
  double cross = 0.0;
  for (int i = 0; i < n; ++i) {
    k.step = static_cast<std::uint64_t>(i);
    const auto [a, b] = core::keyed_normal_pair(k);
    beyond2 += std::abs(a) > 2.0;
    beyond3 += std::abs(a) > 3.0;
    cross += a * b;
  }
  EXPECT_NEAR(static_cast<double>(beyond2) / n, 0.04550, 5 * std::sqrt(0.0455 / n));
  EXPECT_NEAR(static_cast<double>(beyond3) / n, 0.00270, 5 * std::sqrt(0.0027 / n));
  EXPECT_NEAR(cross / n, 0.0, 5.0 / std::sqrt(n));
}

TEST(KeyedNoise, TheFirstOfAPairIsTheSingleDraw) {
  core::NoiseKey k;
  k.seed = 9;
  k.step = 77;
  EXPECT_EQ(core::keyed_normal_pair(k).first, core::keyed_normal(k));
}

TEST(GeometricCamera, WithoutNoiseItSeesTheModelsAngles) {
  const core::Pose leader{0.0, 0.0, 0.3}, follower{-0.2, 0.25, 0.1};
  loop::GeometricCamera cam(0.1, loop::CameraNoise{}, 1);
  const loop::LeaderSighting s = cam.leader_sees(leader, follower, 1, 0);
  const core::State truth = core::relative_state(leader, follower, 0.1);
  EXPECT_NEAR(s.psi, truth(1), 1e-12);
  const core::Output y = core::output_from_view_angles(s.psi, s.xi, cam.follower_sees(follower, leader, 1, 0));
  EXPECT_NEAR(core::wrap_angle(y(1) - truth(2)), 0.0, 1e-12);
}

TEST(GeometricCamera, ItsNoiseHasTheScenariosSpread) {
  const core::Pose leader{0.0, 0.0, 0.0}, follower{-0.3, 0.0, 0.0};
  const loop::CameraNoise noise = loop::CameraNoise::from_variances(1e-4, 2e-4);
  loop::GeometricCamera cam(0.1, noise, 3);
  const double psi0 = loop::GeometricCamera(0.1, loop::CameraNoise{}, 3).leader_sees(leader, follower, 1, 0).psi;
  double sq = 0.0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) sq += std::pow(core::wrap_angle(cam.leader_sees(leader, follower, 1, k).psi - psi0), 2);
  EXPECT_NEAR(std::sqrt(sq / n), 1e-2, 3e-4);
  EXPECT_DOUBLE_EQ(noise.half_beta_sd, 1e-2);
}

TEST(WheelSlip, WithoutSlipARobotMovesExactlyAsApplied) {
  const loop::WheelSlip slip(Eigen::Vector2d::Zero(), 1, 0, 1);
  const core::Velocity u(0.3, -0.2);

  EXPECT_EQ(slip.moved(17, u), u);
}

TEST(WheelSlip, TheSameKeyDrawsTheSameSlipAndOtherRobotsOthers) {
  const Eigen::Vector2d sd(0.003, 0.004);
  const loop::WheelSlip a(sd, 7, 2, 1), b(sd, 7, 2, 1), other(sd, 7, 2, 2);
  const core::Velocity u(0.3, 0.1);

  EXPECT_EQ(a.moved(40, u), b.moved(40, u));
  EXPECT_NE(a.moved(40, u), other.moved(40, u));
  EXPECT_NE(a.moved(40, u), a.moved(41, u));
}

TEST(WheelSlip, ItsSpreadIsTheGivenStandardDeviation) {
  const Eigen::Vector2d sd(0.003, 0.004);
  const loop::WheelSlip slip(sd, 3, 0, 1);
  const core::Velocity u(0.3, 0.1);
  Eigen::Vector2d sum = Eigen::Vector2d::Zero(), sq = Eigen::Vector2d::Zero();
  constexpr int kN = 20000;
  for (int k = 0; k < kN; ++k) {
    const Eigen::Vector2d w = slip.moved(static_cast<std::size_t>(k), u) - u;
    sum += w;
    sq += w.cwiseProduct(w);
  }

  const Eigen::Vector2d mean = sum / kN, spread = (sq / kN - mean.cwiseProduct(mean)).cwiseSqrt();
  EXPECT_NEAR(mean(0), 0.0, 4 * sd(0) / std::sqrt(kN));
  EXPECT_NEAR(mean(1), 0.0, 4 * sd(1) / std::sqrt(kN));
  EXPECT_NEAR(spread(0) / sd(0), 1.0, 0.03);
  EXPECT_NEAR(spread(1) / sd(1), 1.0, 0.03);
}

TEST(StateNoise, AtScaleZeroTheStateIsUntouched) {
  const loop::StateNoise z(Eigen::Vector3d(3e-5, 1e-4, 1e-4).asDiagonal(), 0.0, 0.01, 1, 0, 1);
  const core::State s(0.3, 2.2, 1.0);

  EXPECT_FALSE(z.pushes());
  EXPECT_EQ(z.pushed(17, s), s);
}

TEST(StateNoise, TheSameKeyDrawsTheSamePushAndOtherFollowersOthers) {
  const Eigen::Matrix3d q = Eigen::Vector3d(3e-5, 1e-4, 1e-4).asDiagonal();
  const loop::StateNoise a(q, 1.0, 0.01, 7, 2, 1), b(q, 1.0, 0.01, 7, 2, 1), other(q, 1.0, 0.01, 7, 2, 2);
  const core::State s(0.3, 2.2, 1.0);

  EXPECT_EQ(a.pushed(40, s), b.pushed(40, s));
  EXPECT_NE(a.pushed(40, s), other.pushed(40, s));
  EXPECT_NE(a.pushed(40, s), a.pushed(41, s));
}

TEST(StateNoise, ItsCovarianceIsTcSquaredTimesScaleQ) {
  // (15): s(k+1) = Gamma + Tc z, z ~ N(0, Q): per period Tc^2 Q, here scaled by 2.
  const Eigen::Vector3d qd(3e-5, 9e-5, 4e-5);
  const double tc = 0.01, scale = 2.0;
  const loop::StateNoise z(qd.asDiagonal(), scale, tc, 3, 1, 2);
  const core::State s(0.3, 2.2, 1.0);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sq = Eigen::Matrix3d::Zero();
  constexpr int kN = 30000;
  for (int k = 0; k < kN; ++k) {
    const Eigen::Vector3d w = z.pushed(static_cast<std::size_t>(k), s) - s;
    sum += w;
    sq += w * w.transpose();
  }

  const Eigen::Vector3d mean = sum / kN;
  const Eigen::Matrix3d cov = sq / kN - mean * mean.transpose();
  const Eigen::Vector3d expected = tc * tc * scale * qd;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(mean(i), 0.0, 4 * std::sqrt(expected(i) / kN)) << i;
    EXPECT_NEAR(cov(i, i) / expected(i), 1.0, 0.03) << i;
    for (int j = 0; j < i; ++j) EXPECT_NEAR(cov(i, j) / std::sqrt(expected(i) * expected(j)), 0.0, 0.03) << i << j;
  }
}

}  // namespace
}  // namespace formation
