// Active sensing (loop::ActiveSensing): on a straight leader the range is
// unobservable (det J = 0); with it on, the leader turns, det J leaves 0, the
// follower's range uncertainty falls, and the corridor around the plan holds.

#include "formation/loop/active_sensing.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "formation/core/angles.h"
#include "formation/core/observability.h"

namespace formation::loop {
namespace {

using Policy = ActiveSensingConfig::Policy;

constexpr double kTc = 0.01, kD = 0.1;

/// One follower behind a leader planned straight at 0.3 m/s, its filter fed
/// noise-free view-angles; the leader's input from active sensing (or the plan).
struct StraightRun {
  std::vector<double> det_j, range_sd, cross_track, heading;
  std::vector<double> follower_omega;  ///< [rad/s] the law's commands
  double on_fraction = 0.0;
};

StraightRun run_straight(const ActiveSensingConfig& cfg, double seconds) {
  core::EkfParams ep;
  ep.d = kD;
  ep.tc = kTc;
  const core::ControllerConfig cc{kD, 1.0, 1.0};
  const core::FormationController law(cc);
  const core::Setpoint desired(0.8, core::kPi * 0.8);
  core::Pose leader{0, 0, 0};
  core::Pose follower = core::follower_pose(leader, core::State(0.8, core::kPi * 0.8, 0.0), kD);
  // The filter starts with the range off by 10 % and uncertain (sigma 0.1 m).
  core::FollowerEkf filter(ep, core::State(0.88, core::kPi * 0.8, 0.0), Eigen::Vector3d(1e-2, 1e-4, 1e-4).asDiagonal());
  std::optional<ActiveSensing> as;
  if (cfg.enabled()) as.emplace(cfg, kTc, cc);
  const core::Velocity planned(0.3, 0.0);
  StraightRun out;
  for (int k = 0; k < static_cast<int>(seconds / kTc); ++k) {
    const core::Velocity ul = as ? as->command(planned, {{&filter, desired, true}}) : planned;
    const core::Velocity uf = law.command(filter.state(), desired, core::Setpoint::Zero(), ul);
    out.det_j.push_back(core::det_jbar(core::relative_state(leader, follower, kD), uf, ul, kD));
    out.follower_omega.push_back(uf(1));
    leader = core::unicycle_step(leader, ul, kTc);
    follower = core::unicycle_step(follower, uf, kTc);
    filter.predict(uf, ul);
    const core::State truth = core::relative_state(leader, follower, kD);
    filter.update(core::Output(truth(1), truth(2)));
    out.range_sd.push_back(std::sqrt(filter.covariance()(0, 0)) / filter.state()(0));
    out.cross_track.push_back(as ? as->cross_track() : 0.0);
    out.heading.push_back(as ? as->heading_error() : 0.0);
  }
  out.on_fraction = as ? as->stats().on_fraction() : 0.0;
  return out;
}

double median_abs(std::vector<double> v) {
  for (double& x : v) x = std::abs(x);
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

ActiveSensingConfig config(Policy p) {
  ActiveSensingConfig c;
  c.policy = p;
  c.on_range_sd = 0.01;
  c.off_range_sd = 0.005;
  return c;
}

TEST(ActiveSensing, WithoutItTheRangeStaysUnobservableOnAStraightTract) {
  const StraightRun r = run_straight(ActiveSensingConfig{}, 10.0);

  EXPECT_LT(median_abs(r.det_j), 1e-3);
  EXPECT_GT(r.range_sd.back(), 0.05);  // barely below where it started (0.1 / 0.88)
}

TEST(ActiveSensing, WeaveMakesDetJLeaveZeroAndTheRangeSettle) {
  const StraightRun r = run_straight(config(Policy::kWeave), 10.0);

  EXPECT_GT(median_abs(r.det_j), 0.1);
  EXPECT_LT(r.range_sd.back(), 0.01);
}

TEST(ActiveSensing, RecedingHorizonMakesDetJLeaveZeroAndTheRangeSettle) {
  const StraightRun r = run_straight(config(Policy::kRecedingHorizon), 10.0);

  EXPECT_GT(median_abs(r.det_j), 0.1);
  EXPECT_LT(r.range_sd.back(), 0.01);
}

TEST(ActiveSensing, TheRecedingHorizonDoesNotAskAFollowerBeyondItsLimits) {
  ActiveSensingConfig c = config(Policy::kRecedingHorizon);
  c.max_excitation = 1.5;
  const StraightRun unlimited = run_straight(c, 10.0);
  const double limit = 0.5 * max_abs(unlimited.follower_omega);
  auto beyond = [&](const StraightRun& r) {
    return std::count_if(r.follower_omega.begin(), r.follower_omega.end(),
                         [&](double w) { return std::abs(w) > limit; });
  };
  c.follower_limits = core::Velocity(0.7, limit);

  const StraightRun r = run_straight(c, 10.0);

  // Beyond the limit only where steering back to the plan asks it as well.
  EXPECT_LT(beyond(r), beyond(unlimited) / 4) << beyond(unlimited);
  EXPECT_GT(median_abs(r.det_j), 0.1);
}

TEST(ActiveSensing, TheCorridorHoldsForEitherPolicy) {
  for (Policy p : {Policy::kWeave, Policy::kRecedingHorizon}) {
    ActiveSensingConfig c = config(p);
    c.corridor = 0.03;
    c.heading_bound = 0.2;

    const StraightRun r = run_straight(c, 20.0);

    // The bounds gate the excitation; steering back brings an overshoot in (a few mm, a few mrad).
    EXPECT_LE(max_abs(r.cross_track), c.corridor * 1.2) << static_cast<int>(p);
    EXPECT_LE(max_abs(r.heading), c.heading_bound * 1.2) << static_cast<int>(p);
  }
}

TEST(ActiveSensing, ItGoesOffOnceTheRangeIsKnownIfThePlanIsNotAsked) {
  ActiveSensingConfig c = config(Policy::kRecedingHorizon);
  c.det_j_threshold = 0;  // only the uncertainty turns it on

  const StraightRun r = run_straight(c, 20.0);

  EXPECT_GT(r.on_fraction, 0.0);
  EXPECT_LT(r.on_fraction, 0.9);
}

TEST(ActiveSensing, AStraightPlanKeepsItOn) {
  const StraightRun r = run_straight(config(Policy::kRecedingHorizon), 20.0);

  EXPECT_DOUBLE_EQ(r.on_fraction, 1.0);
}

TEST(ActiveSensing, OffItFliesThePlan) {
  ActiveSensingConfig c = config(Policy::kWeave);
  c.on_range_sd = 1.0;  // never on: the range is never that uncertain, and the plan turns
  c.off_range_sd = 1.0;
  core::EkfParams ep;
  core::FollowerEkf filter(ep, core::State(1.0, 3.0, 0.0), Eigen::Matrix3d::Identity() * 1e-4);
  ActiveSensing as(c, kTc, core::ControllerConfig{kD, 1.0, 1.0});

  const core::Velocity u = as.command(core::Velocity(0.3, 0.2), {{&filter, core::Setpoint(1.0, 3.0), true}});

  EXPECT_DOUBLE_EQ(u(0), 0.3);
  EXPECT_DOUBLE_EQ(u(1), 0.2);
  EXPECT_FALSE(as.on());
}

TEST(ActiveSensing, EachStepReportsThePlannedPathFromTheLeadersStartPose) {
  core::EkfParams ep;
  core::FollowerEkf filter(ep, core::State(1.0, 3.0, 0.0), Eigen::Matrix3d::Identity() * 1e-2);
  const core::Pose start{2.0, -1.0, core::kPi / 2};
  ActiveSensing as(config(Policy::kWeave), kTc, core::ControllerConfig{kD, 1.0, 1.0}, start);
  const core::Velocity planned(0.3, 0.0);

  const core::Velocity u0 = as.command(planned, {{&filter, core::Setpoint(1.0, 3.0), true}});
  const ActiveSensingStep first = as.last();
  for (int k = 1; k < 100; ++k) as.command(planned, {{&filter, core::Setpoint(1.0, 3.0), true}});
  const ActiveSensingStep later = as.last();

  // Step 0 starts at the start pose; 99 steps of 0.3 m/s straight up (theta pi/2) later, 0.297 m further on.
  EXPECT_TRUE(first.on);
  EXPECT_DOUBLE_EQ(first.planned(1), 0.0);
  EXPECT_NE(u0(1), 0.0);  // the weave's excitation
  EXPECT_NEAR(first.planned_pose.x, 2.0, 1e-12);
  EXPECT_NEAR(first.planned_pose.y, -1.0, 1e-12);
  EXPECT_NEAR(first.cross_track, 0.0, 1e-12);
  EXPECT_NEAR(later.planned_pose.x, 2.0, 1e-9);
  EXPECT_NEAR(later.planned_pose.y, -1.0 + 99 * 0.3 * kTc, 1e-9);
  EXPECT_NEAR(later.planned_pose.theta, core::kPi / 2, 1e-12);
  EXPECT_NEAR(later.cross_track, as.cross_track(), 0.3 * kTc * 0.5);  // one step apart
  EXPECT_GT(std::abs(later.cross_track), 0.0);
}

TEST(ActiveSensing, AHeldStepReportsTheExcitationOffAndNothingPlanned) {
  core::EkfParams ep;
  core::FollowerEkf filter(ep, core::State(1.0, 3.0, 0.0), Eigen::Matrix3d::Identity() * 1e-2);
  ActiveSensing as(config(Policy::kWeave), kTc, core::ControllerConfig{kD, 1.0, 1.0});
  as.command(core::Velocity(0.3, 0.0), {{&filter, core::Setpoint(1.0, 3.0), true}});

  as.hold();

  EXPECT_FALSE(as.last().on);
  EXPECT_EQ(as.last().planned, core::Velocity::Zero());
}

TEST(ActiveSensingConfig, ValidateNamesTheField) {
  ActiveSensingConfig c = config(Policy::kRecedingHorizon);
  c.corridor = 0.0;
  ASSERT_TRUE(c.validate(kTc).has_value());
  EXPECT_EQ(c.validate(kTc)->rfind("leader.active_sensing.corridor", 0), 0u);

  c = config(Policy::kRecedingHorizon);
  c.horizon = c.replan / 2;
  ASSERT_TRUE(c.validate(kTc).has_value());
  EXPECT_EQ(c.validate(kTc)->rfind("leader.active_sensing.horizon", 0), 0u);

  c = config(Policy::kWeave);
  c.off_range_sd = c.on_range_sd * 2;
  ASSERT_TRUE(c.validate(kTc).has_value());
  EXPECT_EQ(c.validate(kTc)->rfind("leader.active_sensing.off_range_sd", 0), 0u);
}

}  // namespace
}  // namespace formation::loop
