// Feedback-linearising controller (Eq. 19-22, Proposition 4).
#include "formation/core/controller.h"

#include "test_support.h"

namespace formation {
namespace {

using core::kPi;
using core::State;
using core::Velocity;

TEST(Controller, RejectsZeroMarkerOffset) {
  const core::ControllerConfig c{0.0, 1.0, 1.0};
  ASSERT_TRUE(c.validate().has_value());
  EXPECT_NE(c.validate()->find("d must be > 0"), std::string::npos);
}

TEST(Controller, RejectsNonPositiveGains) {
  EXPECT_TRUE((core::ControllerConfig{0.1, 0.0, 1.0}.validate().has_value()));
  EXPECT_TRUE((core::ControllerConfig{0.1, 1.0, -1.0}.validate().has_value()));
  EXPECT_FALSE((core::ControllerConfig{0.1, 1.0, 1.0}.validate().has_value()));
}

TEST(Controller, LinearisesReducedDynamics) {
  // Applying u_F gives s_r' = p exactly (Eq. 21), at random states.
  for (const auto& pt : test::random_points(30)) {
    const core::FormationController c({pt.d, 2.0, 3.0});
    const core::Setpoint des(0.4, 1.0), rate(0.01, -0.02);
    const Velocity uf = c.command(pt.s, des, rate, pt.ul);
    const State sdot = core::state_derivative(pt.s, uf, pt.ul, pt.d);
    const Eigen::Vector2d p(rate(0) - 2.0 * (pt.s(0) - des(0)),
                            rate(1) - 3.0 * core::wrap_angle(pt.s(1) - des(1)));
    EXPECT_TRUE(test::near(sdot.head<2>(), p, 1e-9));
  }
}

TEST(Controller, PsiErrorTakesTheShortWayAround) {
  const core::FormationController c({0.1, 1.0, 1.0});
  const State s(0.5, kPi - 0.05, 0.0);
  const Velocity ul(0.3, 0.0);
  const Velocity uf = c.command(s, core::Setpoint(0.5, -kPi + 0.05), core::Setpoint::Zero(), ul);
  // error = -0.1 (not 2 pi - 0.1): psi is driven up by 0.1 rad/s.
  EXPECT_NEAR(core::state_derivative(s, uf, ul, 0.1)(1), 0.1, 1e-9);
}

TEST(ClosedLoop, TrueStateConvergesExponentiallyAtGainRates) {
  // Robots integrated in the world frame; the law sees the true state.
  const double d = 0.1, tc = 0.001, k1 = 2.0, k2 = 3.0;
  const core::FormationController c({d, k1, k2});
  core::Pose leader{0, 0, 0};
  const State s0(0.6, 2.0, 0.4);
  core::Pose follower = core::follower_pose(leader, s0, d);
  const core::Setpoint des(0.4, 2.4);
  const Velocity ul(0.3, 0.2);
  double max_beta = 0.0;
  const double t_end = 1.5;
  for (int k = 0; k < static_cast<int>(t_end / tc); ++k) {
    const State s = core::relative_state(leader, follower, d);
    max_beta = std::max(max_beta, std::abs(s(2)));
    const Velocity uf = c.command(s, des, core::Setpoint::Zero(), ul);
    follower = core::unicycle_step(follower, uf, tc);
    leader = core::unicycle_step(leader, ul, tc);
  }
  const State s = core::relative_state(leader, follower, d);
  const double e_rho = (s0(0) - des(0)) * std::exp(-k1 * t_end);
  const double e_psi = (s0(1) - des(1)) * std::exp(-k2 * t_end);
  EXPECT_NEAR(s(0) - des(0), e_rho, 0.02 * std::abs(e_rho) + 1e-4);
  EXPECT_NEAR(core::wrap_angle(s(1) - des(1)), e_psi, 0.02 * std::abs(e_psi) + 1e-4);
  EXPECT_LT(max_beta, kPi);
}

TEST(ClosedLoop, BetaStaysBoundedOverALongRun) {
  // Proposition 4: v_L > 0, bounded omega_L, |beta(0)| < pi.
  const double d = 0.1, tc = 0.01;
  const core::FormationController c({d, 6.0, 6.0});
  core::Pose leader{0, 0, 0};
  core::Pose follower = core::follower_pose(leader, State(0.261, 2.183, 1.047), d);
  double max_beta_late = 0.0;
  for (int k = 0; k < 6000; ++k) {
    const Velocity ul(0.3, (k / 700) % 2 ? kPi / 8 : 0.0);
    const State s = core::relative_state(leader, follower, d);
    if (k > 1000) max_beta_late = std::max(max_beta_late, std::abs(s(2)));
    follower = core::unicycle_step(follower, c.command(s, {0.3, 3 * kPi / 4}, core::Setpoint::Zero(), ul), tc);
    leader = core::unicycle_step(leader, ul, tc);
  }
  EXPECT_LT(max_beta_late, 1.0);
}

}  // namespace
}  // namespace formation
