// Kinematic model (Eq. 1-2): conventions, analytic Jacobian, inverse map.
#include "formation/core/model.h"

#include <limits>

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
