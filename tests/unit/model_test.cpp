// Kinematic model (Eq. 1-2): conventions, analytic Jacobian, inverse map.
#include "formation/core/model.h"

#include <limits>
#include <tuple>
#include <utility>
#include <vector>

#include "test_support.h"

namespace formation {
namespace {

using core::kPi;
using core::Pose;
using core::State;
using core::Velocity;

TEST(WrapAngle, MapsIntoHalfOpenInterval) {
  EXPECT_DOUBLE_EQ(core::wrap_angle(kPi), kPi);
  EXPECT_DOUBLE_EQ(core::wrap_angle(-kPi), kPi);
  EXPECT_NEAR(core::wrap_angle(3 * kPi + 0.1), -kPi + 0.1, 1e-12);
  EXPECT_NEAR(core::wrap_angle(-7.5 * kPi), 0.5 * kPi, 1e-12);
  EXPECT_NEAR(core::wrap_angle(1e6), std::remainder(1e6, 2 * kPi), 1e-9);
}

TEST(Model, InputMatrixTimesInputEqualsRate) {
  for (const auto& p : test::random_points(20)) {
    Eigen::Vector4d u;
    u << p.uf, p.ul;
    EXPECT_TRUE(test::near(core::input_matrix(p.s, p.d) * u,
                           core::state_derivative(p.s, p.uf, p.ul, p.d), 1e-12));
  }
}

TEST(Model, StateJacobianMatchesFiniteDifferences) {
  for (const auto& p : test::random_points(50)) {
    auto f = [&](const State& s) -> State { return core::state_derivative(s, p.uf, p.ul, p.d); };
    EXPECT_TRUE(test::near(core::state_jacobian(p.s, p.uf, p.ul, p.d),
                           test::numeric_jacobian<3, 3>(f, p.s), 1e-6));
  }
}

TEST(Model, RateMatchesTimeDerivativeOfTwoUnicyclePoses) {
  // Integrate the two robots in the world frame and difference s: this checks the
  // sign and frame conventions of G(s), not only its algebra.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> pos(-2, 2), ang(-kPi, kPi), v(-0.5, 0.5), w(-1, 1);
  const double dt = 1e-6;
  for (int i = 0; i < 50; ++i) {
    const Pose leader{pos(rng), pos(rng), ang(rng)};
    const Pose follower{pos(rng), pos(rng), ang(rng)};
    const Velocity ul(v(rng), w(rng)), uf(v(rng), w(rng));
    const double d = 0.1;
    const State s0 = core::relative_state(leader, follower, d);
    if (s0(0) < 0.2) continue;
    const State s1 = core::relative_state(core::unicycle_step(leader, ul, dt),
                                          core::unicycle_step(follower, uf, dt), d);
    State fd = (s1 - s0) / dt;
    fd(1) = core::wrap_angle(s1(1) - s0(1)) / dt;
    fd(2) = core::wrap_angle(s1(2) - s0(2)) / dt;
    EXPECT_TRUE(test::near(core::state_derivative(s0, uf, ul, d), fd, 1e-4)) << "case " << i;
  }
}

TEST(Model, RelativeStepIsTheTwoRobotsArcsFromAnyLeaderPose) {
  // Gamma(s, u) against the plant: both robots on their arcs in the world frame.
  const Pose leader{1.0, -2.0, 0.7};
  for (const auto& p : test::random_points(50)) {
    const State s1 = core::relative_state(core::unicycle_step(leader, p.ul, 0.05),
                                          core::unicycle_step(core::follower_pose(leader, p.s, p.d), p.uf, 0.05), p.d);
    const State step = core::relative_step(p.s, p.uf, p.ul, p.d, 0.05);
    EXPECT_NEAR(step(0), s1(0), 1e-12);
    EXPECT_NEAR(core::wrap_angle(step(1) - s1(1)), 0.0, 1e-12);
    EXPECT_NEAR(core::wrap_angle(step(2) - s1(2)), 0.0, 1e-12);
  }
}

// Gamma(., u) with its angles kept continuous about Gamma(s, u), for differencing.
State unwrapped_step(const State& x, const State& about, const Velocity& uf, const Velocity& ul, double d, double tc) {
  State n = core::relative_step(x, uf, ul, d, tc);
  n(1) = about(1) + core::wrap_angle(n(1) - about(1));
  n(2) = about(2) + core::wrap_angle(n(2) - about(2));
  return n;
}

TEST(Model, RelativeTransitionJacobianMatchesFiniteDifferences) {
  for (double tc : {0.001, 0.01, 0.1}) {
    for (const auto& p : test::random_points(50, 11)) {
      const core::Transition t = core::relative_transition(p.s, p.uf, p.ul, p.d, tc);
      auto f = [&](const State& x) { return unwrapped_step(x, t.next, p.uf, p.ul, p.d, tc); };
      EXPECT_TRUE(test::near(t.jacobian, test::numeric_jacobian<3, 3>(f, p.s), 1e-6)) << "tc " << tc;
    }
  }
}

TEST(Model, RelativeTransitionJacobianHoldsAtEdgeCases) {
  // Standing robots, a straight leader, a turn on the spot, a short range, the
  // marker abeam (gamma = +-pi/2) and the angles at the wrap.
  const std::vector<std::tuple<State, Velocity, Velocity>> cases = {
      {State(0.3, 2.356, 0.0), Velocity::Zero(), Velocity::Zero()},
      {State(0.3, 2.356, 0.0), Velocity(0.3, 0.0), Velocity(0.3, 0.0)},
      {State(0.5, -1.0, 0.4), Velocity(0.0, 3.0), Velocity(0.0, -3.0)},
      {State(0.02, 0.5, 1.0), Velocity(0.2, 0.5), Velocity(0.1, 0.0)},
      {State(0.4, kPi / 2, 0.0), Velocity(0.3, 0.2), Velocity(0.3, 0.39)},
      {State(0.4, kPi - 1e-9, -kPi + 1e-9), Velocity(0.3, 0.2), Velocity(0.3, -0.39)},
  };
  for (const auto& [s, uf, ul] : cases) {
    const core::Transition t = core::relative_transition(s, uf, ul, 0.1, 0.01);
    auto f = [&](const State& x) { return unwrapped_step(x, t.next, uf, ul, 0.1, 0.01); };
    EXPECT_TRUE(test::near(t.jacobian, test::numeric_jacobian<3, 3>(f, s, 1e-7), 1e-5)) << s.transpose();
  }
}

TEST(Model, RelativeStepAgreesWithTheEulerStepToSecondOrder) {
  // Gamma = s + tc G(s) u + O(tc^2), and its Jacobian I + tc dG u / ds + O(tc^2):
  // halving tc quarters the difference.
  for (const auto& p : test::random_points(20, 5)) {
    auto gap = [&](double tc) {
      const core::Transition t = core::relative_transition(p.s, p.uf, p.ul, p.d, tc);
      State e = t.next - (p.s + tc * core::state_derivative(p.s, p.uf, p.ul, p.d));
      e(1) = core::wrap_angle(e(1));
      e(2) = core::wrap_angle(e(2));
      const Eigen::Matrix3d a =
          t.jacobian - (Eigen::Matrix3d::Identity() + tc * core::state_jacobian(p.s, p.uf, p.ul, p.d));
      return std::make_pair(e.cwiseAbs().maxCoeff(), a.cwiseAbs().maxCoeff());
    };
    const auto [e1, a1] = gap(0.02);
    const auto [e2, a2] = gap(0.01);
    EXPECT_NEAR(e2 / e1, 0.25, 0.02);
    EXPECT_NEAR(a2 / a1, 0.25, 0.02);
  }
}

TEST(Model, TheEulerTransitionIsThePapersForwardStep) {
  for (const auto& p : test::random_points(20, 9)) {
    const core::Transition t = core::relative_transition(p.s, p.uf, p.ul, p.d, 0.01, core::Discretization::kEuler);
    State step = p.s + 0.01 * core::state_derivative(p.s, p.uf, p.ul, p.d);
    step(1) = core::wrap_angle(step(1));
    step(2) = core::wrap_angle(step(2));
    EXPECT_TRUE(test::near(t.next, step, 1e-15));
    EXPECT_TRUE(
        test::near(t.jacobian, Eigen::Matrix3d::Identity() + 0.01 * core::state_jacobian(p.s, p.uf, p.ul, p.d), 1e-15));
  }
}

TEST(Model, FollowerPoseInvertsRelativeState) {
  const Pose leader{1.0, -2.0, 0.7};
  for (const auto& p : test::random_points(20)) {
    const Pose f = core::follower_pose(leader, p.s, p.d);
    const State back = core::relative_state(leader, f, p.d);
    EXPECT_NEAR(back(0), p.s(0), 1e-12);
    EXPECT_NEAR(core::wrap_angle(back(1) - p.s(1)), 0.0, 1e-12);
    EXPECT_NEAR(core::wrap_angle(back(2) - p.s(2)), 0.0, 1e-12);
  }
}

TEST(Model, MarkerAheadOfFollowerAlongHeading) {
  const Eigen::Vector2d m = core::marker_position(Pose{1.0, 1.0, kPi / 2}, 0.2);
  EXPECT_TRUE(test::near(m, Eigen::Vector2d(1.0, 1.2), 1e-12));
}

TEST(Model, ViewAngleIsCounterClockwiseFromHeading) {
  const Pose robot{0.0, 0.0, kPi / 2};  // facing +y
  EXPECT_NEAR(core::view_angle(robot, {0.0, 1.0}), 0.0, 1e-12);      // ahead
  EXPECT_NEAR(core::view_angle(robot, {-1.0, 0.0}), kPi / 2, 1e-12);  // left
  EXPECT_NEAR(core::view_angle(robot, {0.0, -1.0}), kPi, 1e-12);      // behind
}

TEST(Model, UnicycleStepFollowsCircleOfRadiusVOverOmega) {
  const Pose p0{0.0, 0.0, 0.0};
  const Pose p = core::unicycle_step(p0, Velocity(0.3, 0.3), kPi / 0.3);  // half a turn
  EXPECT_NEAR(p.x, 0.0, 1e-12);
  EXPECT_NEAR(p.y, 2.0, 1e-12);
  EXPECT_NEAR(std::abs(p.theta), kPi, 1e-12);
}

TEST(Model, UnicycleStepStraightWhenOmegaZero) {
  const Pose p = core::unicycle_step(Pose{1.0, 2.0, kPi / 4}, Velocity(1.0, 0.0), 2.0);
  EXPECT_NEAR(p.x, 1.0 + std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(p.y, 2.0 + std::sqrt(2.0), 1e-12);
}

TEST(Model, UnicycleStepMatchesFineIntegrationAtEveryTurnRate) {
  // Both branches of the chord's sinc (series below |omega dt / 2| = 0.02, quotient above), and the boundary.
  const Pose p0{0.4, -0.3, 2.9};
  for (const double w : {0.0, 1e-7, -0.5, 3.99, 4.0, 4.01, -40.0}) {
    const double dt = 0.01, v = 0.7;
    Pose fine = p0;
    const int n = 20000;
    for (int i = 0; i < n; ++i) {  // midpoint rule, error O((dt / n)^2)
      const double th = p0.theta + (i + 0.5) * w * dt / n;
      fine.x += v * dt / n * std::cos(th);
      fine.y += v * dt / n * std::sin(th);
    }
    fine.theta = p0.theta + w * dt;
    const Pose p = core::unicycle_step(p0, Velocity(v, w), dt);
    EXPECT_NEAR(p.x, fine.x, 1e-12) << "omega " << w;
    EXPECT_NEAR(p.y, fine.y, 1e-12) << "omega " << w;
    EXPECT_NEAR(core::wrap_angle(p.theta - fine.theta), 0.0, 1e-12) << "omega " << w;
  }
}

TEST(Model, TrueViewGivesTheStateAndBothCamerasAngles) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> pos(-2, 2), ang(-kPi, kPi);
  const double d = 0.1;
  for (int i = 0; i < 20; ++i) {
    const Pose l{pos(rng), pos(rng), ang(rng)}, f{pos(rng), pos(rng), ang(rng)};
    const core::TrueView v = core::true_view(l, f, d);
    const Eigen::Vector2d m = core::marker_position(f, d);
    EXPECT_NEAR(v.state(0), std::hypot(m.x() - l.x, m.y() - l.y), 1e-12);
    EXPECT_NEAR(core::wrap_angle(v.state(1) - core::view_angle(l, m)), 0.0, 1e-12);
    EXPECT_NEAR(core::wrap_angle(v.state(2) - (l.theta - f.theta)), 0.0, 1e-12);
    EXPECT_NEAR(core::wrap_angle(v.xi - core::view_angle(l, {f.x, f.y})), 0.0, 1e-12);
    EXPECT_NEAR(core::wrap_angle(v.eta - core::view_angle(f, {l.x, l.y})), 0.0, 1e-12);
    EXPECT_GT(v.eta, -kPi);
    EXPECT_LE(v.eta, kPi);
  }
}

TEST(Model, BetaEqualsMinusXiPlusEtaPlusPi) {
  // Eq. (3): beta from the two cameras' view-angles of each other's centres.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> pos(-2, 2), ang(-kPi, kPi);
  for (int i = 0; i < 20; ++i) {
    const Pose l{pos(rng), pos(rng), ang(rng)}, f{pos(rng), pos(rng), ang(rng)};
    const double xi = core::view_angle(l, {f.x, f.y});
    const double eta = core::view_angle(f, {l.x, l.y});
    EXPECT_NEAR(core::wrap_angle(-xi + eta + kPi - (l.theta - f.theta)), 0.0, 1e-12);
  }
}

TEST(Model, APlausibleVelocityIsFiniteAndWithinTheLimits) {
  const double inf = std::numeric_limits<double>::infinity(), nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(core::is_plausible(core::Velocity(0.5, -1.0), 0.5, 1.0));  // at the limits
  EXPECT_FALSE(core::is_plausible(core::Velocity(0.51, 0.0), 0.5, 1.0));
  EXPECT_FALSE(core::is_plausible(core::Velocity(0.0, -1.01), 0.5, 1.0));
  EXPECT_FALSE(core::is_plausible(core::Velocity(nan, 0.0), inf, inf));
  EXPECT_FALSE(core::is_plausible(core::Velocity(0.0, inf), inf, inf));
  EXPECT_FALSE(core::is_plausible(core::Velocity(1e300, 0.0), inf, inf));  // no limits: still bounded
  EXPECT_TRUE(core::is_plausible(core::Velocity(3.0, 20.0), inf, inf));
}

}  // namespace
}  // namespace formation
