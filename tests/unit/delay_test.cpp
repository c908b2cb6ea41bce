// Delays: the link model (parsing, delay, jitter, loss, order), the delay line,
// the delay-aware filter (exact late fusion), and the simulator's naive and
// delay-aware estimators.
#include <gtest/gtest.h>

#include <cmath>

#include "formation/core/delayed_fusion.h"
#include "formation/netem/netem.h"
#include "formation/scenario/scenario.h"
#include "formation/sim/simulator.h"
#include "test_support.h"

namespace formation {
namespace {

using core::Output;
using core::State;
using core::Velocity;

std::string parse_error(const std::string& spec) {
  try {
    netem::parse_link_fault(spec);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(LinkFault, ParsesTheIssueExample) {
  const auto f = netem::parse_link_fault("eta:follower=2:delay=80ms:jitter=20ms:drop=0.05");
  EXPECT_EQ(f.link, "eta");
  ASSERT_TRUE(f.robot.has_value());
  EXPECT_EQ(*f.robot, 2u);
  EXPECT_DOUBLE_EQ(f.delay, 0.08);
  EXPECT_DOUBLE_EQ(f.jitter, 0.02);
  EXPECT_DOUBLE_EQ(f.drop, 0.05);
  EXPECT_FALSE(f.reorder);
}

TEST(LinkFault, RoundTripsThroughItsSpecString) {
  const auto f =
      netem::parse_link_fault("cmd:robot=0:delay=0.1s:jitter=5ms:dist=exponential:drop=0.2:reorder:from=2s:until=3s");
  const auto g = netem::parse_link_fault(f.to_string());
  EXPECT_EQ(g.link, f.link);
  EXPECT_EQ(*g.robot, 0u);
  EXPECT_NEAR(g.delay, 0.1, 1e-12);
  EXPECT_NEAR(g.jitter, 0.005, 1e-12);
  EXPECT_EQ(g.dist, netem::Jitter::kExponential);
  EXPECT_TRUE(g.reorder);
  EXPECT_NEAR(g.from, 2.0, 1e-12);
  EXPECT_NEAR(g.until, 3.0, 1e-12);
}

TEST(LinkFault, ADurationWithoutAUnitIsRefusedNamingTheFieldAndTheUnits) {
  const std::string e = parse_error("eta:delay=80");
  EXPECT_NE(e.find("delay=80 has no unit"), std::string::npos) << e;
  EXPECT_NE(e.find("s, ms or us"), std::string::npos) << e;
  EXPECT_NE(parse_error("eta:jitter=5").find("jitter=5 has no unit"), std::string::npos);
}

TEST(LinkFault, AnExecutorFaultNamesAFollowerAndTakesItDownInItsWindow) {
  const auto f = netem::parse_link_fault("executor:follower=2:drop=1:from=6.5s:until=7.5s");
  EXPECT_FALSE(netem::executor_down({f}, 2, 6.49));
  EXPECT_TRUE(netem::executor_down({f}, 2, 6.5));
  EXPECT_TRUE(netem::executor_down({f}, 2, 7.49));
  EXPECT_FALSE(netem::executor_down({f}, 2, 7.5));
  EXPECT_FALSE(netem::executor_down({f}, 1, 7.0));
}

TEST(LinkFault, AnExecutorFaultCanTakeTheLeadersExecutorDown) {
  const auto f = netem::parse_link_fault("executor:robot=0:drop=1:from=8s:until=9s");
  EXPECT_TRUE(netem::executor_down({f}, 0, 8.0));
  EXPECT_FALSE(netem::executor_down({f}, 1, 8.0));
}

TEST(LinkFault, AnExecutorFaultOtherThanDownIsRefusedSayingWhatItTakes) {
  EXPECT_NE(parse_error("executor:drop=1").find("follower=N"), std::string::npos);
  EXPECT_NE(parse_error("executor:follower=1:drop=0.5").find("drop=1 with from/until"), std::string::npos);
  EXPECT_NE(parse_error("executor:follower=1:drop=1:delay=5ms").find("no delay"), std::string::npos);
}

TEST(LinkModel, AFaultWithAWindowActsOnlyOnTheSamplesSentInIt) {
  netem::LinkModel link(netem::parse_link_fault("eta:drop=1:from=1s:until=2s"), 1);
  EXPECT_EQ(link.deliver_time(0.99), std::optional<double>(0.99));
  EXPECT_FALSE(link.deliver_time(1.0));
  EXPECT_FALSE(link.deliver_time(1.99));
  EXPECT_EQ(link.deliver_time(2.0), std::optional<double>(2.0));
  EXPECT_EQ(link.dropped(), 2u);
}

TEST(LinkFault, ErrorsNameTheField) {
  EXPECT_NE(parse_error("eta:delay=-5ms").find("delay must be >= 0"), std::string::npos);
  EXPECT_NE(parse_error("eta:drop=1.5").find("drop must be in [0, 1]"), std::string::npos);
  EXPECT_NE(parse_error("eta:delay=5 parsecs").find("unknown unit"), std::string::npos);
  EXPECT_NE(parse_error("eta:speed=3").find("unknown field speed"), std::string::npos);
  EXPECT_NE(parse_error("wormhole:delay=1ms").find("unknown link wormhole"), std::string::npos);
  EXPECT_NE(parse_error("eta:follower=0").find("follower must be a robot id"), std::string::npos);
  EXPECT_NE(parse_error("xi:robot=3").find("xi is the leader's camera"), std::string::npos);
  EXPECT_NE(parse_error("eta:drop=1:from=2s:until=1s").find("until must be after from"), std::string::npos);
}

TEST(LinkFault, ObsCoversBothCamerasXiAndEtaOneEach) {
  const auto xi = netem::parse_link_fault("xi:delay=1ms"), eta = netem::parse_link_fault("eta:follower=2");
  EXPECT_TRUE(xi.applies("obs", 0));
  EXPECT_FALSE(xi.applies("obs", 1));
  EXPECT_TRUE(eta.applies("obs", 2));
  EXPECT_FALSE(eta.applies("obs", 1));
  EXPECT_FALSE(eta.applies("cmd", 2));
}

TEST(LinkModel, FixedDelayIsAddedToEverySample) {
  netem::LinkModel link(netem::parse_link_fault("cmd:delay=80ms"), 1);
  for (int i = 0; i < 100; ++i) EXPECT_DOUBLE_EQ(*link.deliver_time(i * 0.01), i * 0.01 + 0.08);
}

TEST(LinkModel, UniformJitterHasTheRightMeanAndSpread) {
  netem::LinkModel link(netem::parse_link_fault("cmd:delay=100ms:jitter=20ms:reorder"), 7);
  double sum = 0.0, lo = 1.0, hi = 0.0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const double dt = *link.deliver_time(i * 0.01) - i * 0.01;
    sum += dt;
    lo = std::min(lo, dt);
    hi = std::max(hi, dt);
  }
  EXPECT_NEAR(sum / n, 0.100, 0.0005);  // sd of the mean: 0.02/sqrt(3 n) = 8e-5
  EXPECT_GE(lo, 0.080);
  EXPECT_LE(hi, 0.120);
}

TEST(LinkModel, DropRateWithinBinomialBounds) {
  netem::LinkModel link(netem::parse_link_fault("eta:drop=0.05"), 3);
  const int n = 20000;
  for (int i = 0; i < n; ++i) link.deliver_time(i * 0.01);
  // Binomial(n, 0.05): sd = sqrt(n p (1 - p)) = 30.8; 5 sd either side.
  EXPECT_NEAR(static_cast<double>(link.dropped()), 0.05 * n, 5 * 30.8);
  EXPECT_EQ(link.sent(), static_cast<std::uint64_t>(n));
}

TEST(LinkModel, WithoutReorderSamplesNeverOvertake) {
  netem::LinkModel link(netem::parse_link_fault("obs:delay=50ms:jitter=40ms"), 5);
  double last = -1.0;
  for (int i = 0; i < 5000; ++i) {
    const double at = *link.deliver_time(i * 0.01);
    EXPECT_GE(at, last);
    last = at;
  }
}

TEST(LinkModel, WithReorderJitterBeyondThePeriodReorders) {
  netem::LinkModel link(netem::parse_link_fault("obs:delay=50ms:jitter=40ms:reorder"), 5);
  int overtaken = 0;
  double last = -1.0;
  for (int i = 0; i < 5000; ++i) {
    const double at = *link.deliver_time(i * 0.01);
    overtaken += at < last;
    last = at;
  }
  EXPECT_GT(overtaken, 500);
}

TEST(LinkModel, SameSeedSameDraws) {
  const auto f = netem::parse_link_fault("obs:delay=50ms:jitter=10ms:dist=normal:drop=0.1");
  netem::LinkModel a(f, 11), b(f, 11);
  for (int i = 0; i < 1000; ++i) EXPECT_EQ(a.deliver_time(i * 0.01), b.deliver_time(i * 0.01));
}

TEST(DelayLine, DeliversInTimeOrderAndOnlyWhenDue) {
  netem::DelayLine<int> line;
  line.push(0.3, 3);
  line.push(0.1, 1);
  line.push(0.2, 2);
  std::vector<int> got;
  std::vector<double> at;
  line.pop_due(0.25, [&](int v, double when) {
    got.push_back(v);
    at.push_back(when);
  });
  EXPECT_EQ(got, (std::vector<int>{1, 2}));
  EXPECT_EQ(at, (std::vector<double>{0.1, 0.2}));
  ASSERT_TRUE(line.next_due().has_value());
  EXPECT_DOUBLE_EQ(*line.next_due(), 0.3);
}

core::EkfParams params() {
  core::EkfParams p;
  p.d = 0.1;
  p.tc = 0.01;
  p.q = Eigen::Vector3d(3e-5, 1e-4, 1e-4).asDiagonal();
  p.r = Eigen::Vector2d(1e-4, 1e-4).asDiagonal();
  return p;
}

/// Noise-free measurement of s.
Output measure(const State& s) { return Output(s(1), s(2)); }

const Velocity kUf(0.32, 0.2), kUl(0.3, 0.39);

TEST(DelayAwareEkf, WithoutLateMeasurementsEqualsThePlainFilterExactly) {
  const Eigen::Matrix3d p0 = Eigen::Vector3d(1e-2, 1e-2, 1e-2).asDiagonal();
  core::FollowerEkf plain(params(), State(0.45, 2.0, 0.9), p0);
  core::DelayAwareEkf aware(plain, 50);
  State truth(0.3, 2.3, 1.0);
  for (int k = 0; k < 200; ++k) {
    plain.update(measure(truth));
    aware.fuse(static_cast<std::size_t>(k), measure(truth));
    ASSERT_EQ(aware.state(), plain.state()) << "step " << k;  // bit for bit
    ASSERT_EQ(aware.covariance(), plain.covariance());
    const core::InputMatrix g = core::input_matrix(plain.state(), 0.1);
    plain.predict(g, kUf, kUl);
    aware.predict(g, kUf, kUl);
    truth = core::relative_step(truth, kUf, kUl, 0.1, 0.01);
  }
}

TEST(DelayAwareEkf, ALateMeasurementEndsWhereAnOnTimeOneWould) {
  const Eigen::Matrix3d p0 = Eigen::Vector3d(1e-2, 1e-2, 1e-2).asDiagonal();
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), p0);
  core::DelayAwareEkf on_time(start, 50), late(start, 50);
  State truth(0.3, 2.3, 1.0);
  std::vector<Output> y;
  for (int k = 0; k < 30; ++k) {
    y.push_back(measure(truth));
    on_time.fuse(static_cast<std::size_t>(k), y.back());
    if (k >= 7) late.fuse(static_cast<std::size_t>(k - 7), y[static_cast<std::size_t>(k - 7)]);  // 7 steps late
    const core::InputMatrix g1 = core::input_matrix(on_time.state(), 0.1);
    const core::InputMatrix g2 = core::input_matrix(late.state(), 0.1);
    on_time.predict(g1, kUf, kUl);
    late.predict(g2, kUf, kUl);
    truth = core::relative_step(truth, kUf, kUl, 0.1, 0.01);
  }
  // Catch the late one up: the last 7 measurements arrive now.
  for (int j = 23; j < 30; ++j) late.fuse(static_cast<std::size_t>(j), y[static_cast<std::size_t>(j)]);
  EXPECT_TRUE(test::near(late.state(), on_time.state(), 1e-12));
  EXPECT_TRUE(test::near(late.covariance(), on_time.covariance(), 1e-12));
  EXPECT_EQ(late.stats().late, 30u);
}

TEST(DelayAwareEkf, OutOfOrderMeasurementsGiveTheSameEstimate) {
  const Eigen::Matrix3d p0 = Eigen::Vector3d(1e-2, 1e-2, 1e-2).asDiagonal();
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), p0);
  core::DelayAwareEkf in_order(start, 50), shuffled(start, 50);
  State truth(0.3, 2.3, 1.0);
  std::vector<Output> y;
  for (int k = 0; k < 10; ++k) {
    y.push_back(measure(truth));
    for (auto* f : {&in_order, &shuffled}) f->predict(core::input_matrix(f->state(), 0.1), kUf, kUl);
    truth = core::relative_step(truth, kUf, kUl, 0.1, 0.01);
  }
  for (std::size_t j : {0, 1, 2, 3, 4, 5, 6, 7, 8, 9}) in_order.fuse(j, y[j]);
  for (std::size_t j : {7, 2, 9, 0, 5, 1, 8, 3, 6, 4}) shuffled.fuse(j, y[j]);
  EXPECT_TRUE(test::near(shuffled.state(), in_order.state(), 1e-12));
  EXPECT_TRUE(test::near(shuffled.covariance(), in_order.covariance(), 1e-12));
}

TEST(DelayAwareEkf, RefusesWhatIsOlderThanItsHistoryOrTwiceTheSameStep) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf f(start, 5);
  for (int k = 0; k < 10; ++k) f.predict(core::input_matrix(f.state(), 0.1), kUf, kUl);
  EXPECT_EQ(f.step(), 10u);
  EXPECT_EQ(f.fuse(4, Output(2.0, 0.9)), core::DelayAwareEkf::Fusion::kTooOld);
  EXPECT_EQ(f.fuse(5, Output(2.0, 0.9)), core::DelayAwareEkf::Fusion::kFused);
  EXPECT_EQ(f.fuse(5, Output(2.0, 0.9)), core::DelayAwareEkf::Fusion::kDuplicate);
  EXPECT_EQ(f.fuse(11, Output(2.0, 0.9)), core::DelayAwareEkf::Fusion::kFuture);
}

/// Runs f over steps [0, n): fuse the measurement of the truth at each step
/// (if `measured`), then predict with the inputs assumed (u_f(k), u_l(k));
/// the truth moves with those the robots really applied (f_real(k), l_real(k)).
template <typename F, typename L, typename FR, typename LR>
void run_both(core::DelayAwareEkf& f, std::size_t n, F u_f, L u_l, FR f_real, LR l_real, bool measured = true) {
  State truth(0.3, 2.3, 1.0);
  for (std::size_t k = 0; k < n; ++k) {
    if (measured) f.fuse(k, measure(truth));
    f.predict(core::input_matrix(f.state(), 0.1), u_f(k), u_l(k));
    truth = core::relative_step(truth, f_real(k), l_real(k), 0.1, 0.01);
  }
}

/// run_both with the leader on kUl throughout.
template <typename Assumed, typename Real>
void run(core::DelayAwareEkf& f, std::size_t n, Assumed u_f, Real real, bool measured = true) {
  auto leader = [](std::size_t) { return kUl; };
  run_both(f, n, u_f, leader, real, leader, measured);
}

TEST(DelayAwareEkf, RevisedFollowerInputsEndWhereHavingPredictedWithThemWould) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf assumed_moving(start, 50), knew_it_stopped(start, 50);
  auto stops_at_12 = [](std::size_t k) { return k < 12 ? kUf : Velocity::Zero(); };
  run(assumed_moving, 30, [](std::size_t) { return kUf; }, stops_at_12);
  run(knew_it_stopped, 30, stops_at_12, stops_at_12);

  const bool whole = assumed_moving.revise_follower_input(12, Velocity::Zero());

  EXPECT_TRUE(whole);
  EXPECT_EQ(assumed_moving.step(), 30u);
  EXPECT_TRUE(test::near(assumed_moving.state(), knew_it_stopped.state(), 1e-12));
  EXPECT_TRUE(test::near(assumed_moving.covariance(), knew_it_stopped.covariance(), 1e-12));
}

TEST(DelayAwareEkf, RevisedLeaderInputsEndWhereHavingPredictedWithThemWould) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf assumed_moving(start, 50), knew_it_stopped(start, 50);
  auto follower = [](std::size_t) { return kUf; };
  auto leader_stops_at_12 = [](std::size_t k) { return k < 12 ? kUl : Velocity::Zero(); };
  run_both(
      assumed_moving, 30, follower, [](std::size_t) { return kUl; }, follower, leader_stops_at_12);
  run_both(knew_it_stopped, 30, follower, leader_stops_at_12, follower, leader_stops_at_12);

  const bool whole = assumed_moving.revise_leader_input(12, Velocity::Zero());

  EXPECT_TRUE(whole);
  EXPECT_TRUE(test::near(assumed_moving.state(), knew_it_stopped.state(), 1e-12));
  EXPECT_TRUE(test::near(assumed_moving.covariance(), knew_it_stopped.covariance(), 1e-12));
}

TEST(DelayAwareEkf, RevisingMovesTheEstimateWithoutMeasurements) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf f(start, 50), reference(start, 50);
  auto moving = [](std::size_t) { return kUf; };
  auto stops_at_5 = [](std::size_t k) { return k < 5 ? kUf : Velocity::Zero(); };
  run(f, 25, moving, stops_at_5, false);
  run(reference, 25, stops_at_5, stops_at_5, false);
  const double before = (f.state() - reference.state()).norm();

  f.revise_follower_input(5, Velocity::Zero());

  EXPECT_GT(before, 1e-3);  // the wrong inputs did move it
  EXPECT_TRUE(test::near(f.state(), reference.state(), 1e-12));
}

TEST(DelayAwareEkf, RevisingBeyondTheHistoryStartsAtTheOldestStepHeld) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf f(start, 5), reference(start, 5);
  run(f, 10, [](std::size_t) { return kUf; }, [](std::size_t) { return kUf; });
  auto stops_at_5 = [](std::size_t k) { return k < 5 ? kUf : Velocity::Zero(); };
  run(reference, 10, stops_at_5, [](std::size_t) { return kUf; });  // same measurements as f

  const bool whole = f.revise_follower_input(2, Velocity::Zero());

  EXPECT_FALSE(whole);
  EXPECT_TRUE(test::near(f.state(), reference.state(), 1e-12));
}

TEST(DelayAwareEkf, RevisingFromNowOnChangesNothing) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf f(start, 5);
  run(f, 10, [](std::size_t) { return kUf; }, [](std::size_t) { return kUf; });
  const State before = f.state();

  EXPECT_TRUE(f.revise_follower_input(10, Velocity::Zero()));
  EXPECT_EQ(f.state(), before);
}

TEST(DelayAwareEkf, AppliedInputsReportedAfterwardsEndWhereKnowingThemWould) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf assumed(start, 50), knew(start, 50);
  // The follower ran step 8 on step 7's command and stood over 9-11 (its
  // watchdog); the leader stood over 10.
  const Velocity stale(0.25, -0.1);
  auto f_real = [&](std::size_t k) { return k == 8 ? stale : (k >= 9 && k <= 11) ? Velocity::Zero() : kUf; };
  auto l_real = [](std::size_t k) { return k == 10 ? Velocity::Zero() : kUl; };
  run_both(assumed, 30, [](std::size_t) { return kUf; }, [](std::size_t) { return kUl; }, f_real, l_real);
  run_both(knew, 30, f_real, l_real, f_real, l_real);
  const double before = (assumed.state() - knew.state()).norm();

  for (std::size_t k = 0; k < 30; ++k) assumed.revise_applied(k, f_real(k), l_real(k));

  EXPECT_GT(before, 1e-4);
  EXPECT_TRUE(test::near(assumed.state(), knew.state(), 1e-12));
  EXPECT_TRUE(test::near(assumed.covariance(), knew.covariance(), 1e-12));
  EXPECT_EQ(assumed.stats().revised, 4u);  // steps 8, 9, 10, 11
}

TEST(DelayAwareEkf, AReportOfTheInputsAssumedRedoesNothing) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf f(start, 50);
  run(f, 20, [](std::size_t) { return kUf; }, [](std::size_t) { return kUf; });
  const State before = f.state();
  const auto replayed = f.stats().replayed_steps;

  const auto r = f.revise_applied(12, Velocity(kUf(0) + 1e-12, kUf(1)), std::nullopt);

  EXPECT_EQ(r, core::DelayAwareEkf::Revision::kUnchanged);
  EXPECT_EQ(f.state(), before);  // bit for bit
  EXPECT_EQ(f.stats().replayed_steps, replayed);
}

TEST(DelayAwareEkf, AReportOnlyOfTheLeaderRevisesOnlyItsInput) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf f(start, 50), knew(start, 50);
  auto l_real = [](std::size_t k) { return k == 6 ? Velocity::Zero() : kUl; };
  auto moving = [](std::size_t) { return kUf; };
  run_both(f, 15, moving, [](std::size_t) { return kUl; }, moving, l_real);
  run_both(knew, 15, moving, l_real, moving, l_real);

  EXPECT_EQ(f.revise_applied(6, std::nullopt, Velocity::Zero()), core::DelayAwareEkf::Revision::kRevised);
  EXPECT_TRUE(test::near(f.state(), knew.state(), 1e-12));
}

TEST(DelayAwareEkf, AReportBeyondTheHistoryOrOfAStepNotYetPredictedIsRefused) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf f(start, 5);
  run(f, 10, [](std::size_t) { return kUf; }, [](std::size_t) { return kUf; });
  const State before = f.state();

  EXPECT_EQ(f.revise_applied(4, Velocity::Zero(), std::nullopt), core::DelayAwareEkf::Revision::kTooOld);
  EXPECT_EQ(f.revise_applied(10, Velocity::Zero(), std::nullopt), core::DelayAwareEkf::Revision::kNotYet);
  EXPECT_EQ(f.state(), before);
}

TEST(DelayAwareEkf, InterleavedReportsOfFollowerAndLeaderEndWhereKnowingThemWould) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf assumed(start, 50), knew(start, 50);
  // The follower stood over steps 8 and 9, the leader over 9 and 10.
  auto f_real = [](std::size_t k) { return k == 8 || k == 9 ? Velocity::Zero() : kUf; };
  auto l_real = [](std::size_t k) { return k == 9 || k == 10 ? Velocity::Zero() : kUl; };
  run_both(assumed, 20, [](std::size_t) { return kUf; }, [](std::size_t) { return kUl; }, f_real, l_real);
  run_both(knew, 20, f_real, l_real, f_real, l_real);
  const std::vector<core::AppliedReport> follower{{7, kUf}, {8, Velocity::Zero()}, {9, Velocity::Zero()}};
  const std::vector<core::AppliedReport> leader{{9, Velocity::Zero()}, {10, Velocity::Zero()}, {11, kUl}};

  const std::size_t revised = core::revise_applied(assumed, follower, leader);

  EXPECT_EQ(revised, 3u);  // steps 8, 9 (both at once) and 10; 7 and 11 as assumed
  EXPECT_TRUE(test::near(assumed.state(), knew.state(), 1e-12));
  EXPECT_TRUE(test::near(assumed.covariance(), knew.covariance(), 1e-12));
}

TEST(DelayAwareEkf, ResetStartsAtTheGivenStepWithNoHistory) {
  const core::FollowerEkf start(params(), State(0.45, 2.0, 0.9), Eigen::Matrix3d::Identity() * 1e-2);
  core::DelayAwareEkf f(start, 5);
  run(f, 10, [](std::size_t) { return kUf; }, [](std::size_t) { return kUf; });
  const Eigen::Matrix3d p0 = Eigen::Matrix3d::Identity() * 4e-2;

  f.reset(State(0.6, 1.0, 0.2), p0, 40);

  EXPECT_EQ(f.step(), 40u);
  EXPECT_TRUE(test::near(f.state(), State(0.6, 1.0, 0.2), 0.0));
  EXPECT_TRUE(test::near(f.covariance(), p0, 0.0));
  EXPECT_EQ(f.fuse(39, Output(1.0, 0.2)), core::DelayAwareEkf::Fusion::kTooOld);
}

TEST(InputDelay, AppliesEachCommandLagStepsAfterItWasIssued) {
  core::InputDelay d(3);
  for (int k = 0; k < 10; ++k) d.issue(Velocity(k, -k));
  EXPECT_EQ(d.applied(9), Velocity(6, -6));
  EXPECT_EQ(d.applied(11), Velocity(8, -8));  // a step ahead: the forecast reads these
  core::InputDelay fresh(2);
  fresh.issue(Velocity(1, 1));
  EXPECT_EQ(fresh.applied(0), Velocity::Zero());  // nothing has arrived yet
}

TEST(InputDelay, LagFromDelayRoundsToTheStepTheCommandReaches) {
  EXPECT_EQ(core::action_lag(0.0, 0.01), 0u);
  EXPECT_EQ(core::action_lag(0.004, 0.01), 0u);  // within the first half period: on time
  EXPECT_EQ(core::action_lag(0.1, 0.01), 10u);
  EXPECT_EQ(core::action_lag(0.0151, 0.01), 2u);
}

TEST(InputDelay, ForecastFollowsTheInputsOnTheirWay) {
  core::InputDelay f(5), l(0);
  for (int k = 0; k < 5; ++k) f.issue(kUf);
  l.issue(kUl);
  const State s(0.4, 2.0, 0.5);
  State expected = s;
  for (int m = 0; m < 5; ++m) expected = core::relative_step(expected, f.applied(4 + m), kUl, 0.1, 0.01);
  EXPECT_TRUE(test::near(core::forecast(s, 4, f, l, 0.1, 0.01), expected, 1e-15));
}

sim::SimOptions study(sim::EstimatorKind kind, const std::string& fault, bool applied_inputs = true) {
  sim::SimOptions o;
  o.trials = 3;
  o.seed = 1;
  o.estimator = kind;
  o.applied_inputs = applied_inputs;
  if (!fault.empty()) o.faults.push_back(netem::parse_link_fault(fault));
  return o;
}

const scenario::Scenario& paper() {
  static const auto sc = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt");
  return sc;
}

TEST(DelaySim, AnExecutorDownStandsItsRobotAndTheLoopLosesItAsExecutorSilent) {
  const auto r = sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "executor:follower=2:drop=1:from=6.5s:until=7.5s"));
  const std::size_t q = paper().follower_count(), k0 = 650, k1 = 749;  // steps of 6.5 s and 7.49 s
  const sim::StepRow& before = r.rows[k0 * q + 1];
  const sim::StepRow& during = r.rows[k1 * q + 1];
  EXPECT_EQ(before.follower, 2);
  EXPECT_EQ(during.follower_pose.x, before.follower_pose.x);  // it stands
  EXPECT_EQ(during.follower_pose.theta, before.follower_pose.theta);
  EXPECT_NE(r.rows[k1 * q].follower_pose.x, r.rows[k0 * q].follower_pose.x);  // follower 1 does not
  ASSERT_GE(r.events.size(), 2u);
  EXPECT_EQ(r.events[0].kind, loop::LoopEvent::Kind::kLost);
  EXPECT_EQ(r.events[0].follower, 2u);
  EXPECT_EQ(r.events[0].why, loop::Silence::kExecutor);
  ASSERT_TRUE(r.events[0].repredicted_from.has_value());
  EXPECT_EQ(*r.events[0].repredicted_from, k0);  // from its last pose (6.49 s) on, stopped
  EXPECT_EQ(r.events[1].kind, loop::LoopEvent::Kind::kBack);
  EXPECT_NEAR(r.events[1].step * paper().tc, 7.5, 1e-9);
}

/// The leader's executor down for [8, 10) s: every follower is lost as "leader
/// executor silent", its filter redone with the leader standing from its last
/// pose, and back at 10 s with the range it kept within 3 cm of the truth (on
/// u_L it would have predicted the leader 0.5 m on).
void expect_leader_executor_down_handled(loop::Architecture architecture) {
  const auto sc = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt",
                                          loop::to_string(architecture));
  sim::SimOptions o = study(sim::EstimatorKind::kDelayAware, "executor:robot=0:drop=1:from=8s:until=10s");
  o.trials = 1;

  const auto r = sim::simulate(sc, o);

  for (std::size_t f : {1u, 2u}) {
    std::vector<loop::LoopEvent> mine;
    for (const auto& e : r.events)
      if (e.follower == f) mine.push_back(e);
    ASSERT_GE(mine.size(), 2u) << "follower " << f;
    EXPECT_EQ(mine[0].kind, loop::LoopEvent::Kind::kLost);
    EXPECT_EQ(mine[0].why, loop::Silence::kLeaderExecutor);
    EXPECT_EQ(mine[0].repredicted_from, std::optional<std::size_t>(800));  // from its last pose (7.99 s) on
    EXPECT_EQ(mine[1].kind, loop::LoopEvent::Kind::kBack);
    EXPECT_NEAR(mine[1].step * sc.tc, 10.0, 0.02);
    ASSERT_TRUE(mine[1].true_range.has_value());
    EXPECT_NEAR(mine[1].range, *mine[1].true_range, 0.03) << "follower " << f;
  }
}

TEST(DelaySim, ALeaderExecutorDownIsPredictedStandingCentralized) {
  expect_leader_executor_down_handled(loop::Architecture::kCentralized);
}

TEST(DelaySim, ALeaderExecutorDownIsPredictedStandingDecentralized) {
  expect_leader_executor_down_handled(loop::Architecture::kDecentralized);
}

TEST(DelaySim, ZeroDelayNaiveAndDelayAwareAgreeExactly) {
  const auto naive = sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "eta:delay=0ms"));
  const auto aware = sim::simulate(paper(), study(sim::EstimatorKind::kDelayAware, "eta:delay=0ms"));
  ASSERT_EQ(naive.rows.size(), aware.rows.size());
  for (std::size_t i = 0; i < naive.rows.size(); ++i) {
    ASSERT_EQ(naive.rows[i].estimate, aware.rows[i].estimate) << "row " << i;
    ASSERT_EQ(naive.rows[i].follower_pose.x, aware.rows[i].follower_pose.x);
  }
}

TEST(DelaySim, DelayAwareRecoversTheFormationUnderEtaDelay) {
  const auto naive = sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "eta:delay=100ms")).summary;
  const auto aware = sim::simulate(paper(), study(sim::EstimatorKind::kDelayAware, "eta:delay=100ms")).summary;
  EXPECT_LT(aware.curved.rho_error_mean_abs, 0.5 * naive.curved.rho_error_mean_abs);
}

TEST(DelaySim, DelayAwareRecoversTheFormationUnderCommandDelayWithTheCommandsAsInputs) {
  // The paper's filter predicts with the commands as issued, moves not made yet.
  const auto naive = sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "cmd:delay=100ms", false)).summary;
  const auto aware = sim::simulate(paper(), study(sim::EstimatorKind::kDelayAware, "cmd:delay=100ms", false)).summary;
  EXPECT_LT(aware.curved.rho_error_mean_abs, 0.5 * naive.curved.rho_error_mean_abs);
}

TEST(DelaySim, TheAppliedInputsTakeTheCommandDelaysErrorOutOfTheNaiveFilter) {
  const auto commanded = sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "cmd:delay=50ms", false)).summary;
  const auto applied = sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "cmd:delay=50ms", true)).summary;
  EXPECT_LT(applied.curved.rho_estimate_error_mean_abs, 0.2 * commanded.curved.rho_estimate_error_mean_abs);
  EXPECT_LT(applied.curved.rho_error_mean_abs, 0.2 * commanded.curved.rho_error_mean_abs);
}

TEST(DelaySim, BeyondTheLoopsDelayMarginOnlyThePredictorHoldsTheFormation) {
  // 200 ms = 20 periods of command delay: the law on the current state (right,
  // from the applied inputs) acts too late and the loop oscillates, bounded
  // only by the robots' limits (0.7 m/s): centimetres off; the delay-aware law
  // on the state forecast for when its command acts holds the formation.
  const auto naive = sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "cmd:delay=200ms")).summary;
  const auto aware = sim::simulate(paper(), study(sim::EstimatorKind::kDelayAware, "cmd:delay=200ms")).summary;
  EXPECT_LT(aware.curved.rho_error_mean_abs, 0.005);
  EXPECT_GT(naive.curved.rho_error_mean_abs, 0.03);
  EXPECT_GT(naive.curved.rho_error_mean_abs, 10.0 * aware.curved.rho_error_mean_abs);
}

TEST(DelaySim, DroppedSamplesAreCounted) {
  const auto r = sim::simulate(paper(), study(sim::EstimatorKind::kDelayAware, "eta:drop=0.1"));
  EXPECT_GT(r.links.dropped, 0u);
  EXPECT_NEAR(static_cast<double>(r.links.dropped) / r.links.sent, 0.1, 0.01);
}

TEST(DelaySim, APerfectCommandLinkNeverStopsARobot) {
  EXPECT_EQ(sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "")).links.watchdog_stops, 0u);
}

TEST(DelaySim, LostCommandsStopTheRobotsAsOftenAsTheirWatchdogSays) {
  // The paper's command_timeout is 3 Tc: a robot moving at step k - 1 stops at
  // step k when commands k - 2, k - 1 and k are lost and k - 3 was not (p^3 (1 - p)
  // per robot and step); 3 robots, 4000 steps, 3 trials.
  const auto r = sim::simulate(paper(), study(sim::EstimatorKind::kNaive, "cmd:drop=0.5"));
  const double expected = 3 * 4000 * 3 * 0.5 * 0.5 * 0.5 * 0.5;
  EXPECT_NEAR(static_cast<double>(r.links.watchdog_stops), expected, 0.15 * expected);
}

TEST(DelaySim, RefusesALinkItDoesNotModel) {
  EXPECT_TRUE(study(sim::EstimatorKind::kNaive, "pose:delay=1ms").validate().has_value());
}

}  // namespace
}  // namespace formation
