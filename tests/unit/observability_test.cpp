// Observability monitor (Eq. 7, 12-14): analytic EOJ rows against finite
// differences, det(Jbar) closed form, closed-form smallest singular value.
#include "formation/core/observability.h"

#include <Eigen/LU>
#include <Eigen/SVD>

#include "test_support.h"

namespace formation {
namespace {

using core::State;

TEST(Observability, PsiRateHessianMatchesFiniteDifferences) {
  for (const auto& p : test::random_points(50)) {
    auto grad = [&](const State& s) -> Eigen::Vector3d {
      return core::state_jacobian(s, p.uf, p.ul, p.d).row(1).transpose();
    };
    EXPECT_TRUE(test::near(core::psi_rate_hessian(p.s, p.uf, p.ul, p.d),
                           test::numeric_jacobian<3, 3>(grad, p.s, 1e-5), 1e-5));
  }
}

TEST(Observability, EojRowsMatchFiniteDifferencesOfOutputDerivatives) {
  for (const auto& p : test::random_points(50)) {
    const auto j = core::extended_output_jacobian(p.s, p.uf, p.ul, p.d);
    auto psi_rate = [&](const State& s) { return core::state_derivative(s, p.uf, p.ul, p.d)(1); };
    auto psi_acc = [&](const State& s) { return core::psi_second_derivative(s, p.uf, p.ul, p.d); };
    auto beta_rate = [&](const State& s) { return core::state_derivative(s, p.uf, p.ul, p.d)(2); };
    EXPECT_TRUE(test::near(j.row(0), Eigen::RowVector3d(0, 1, 0), 0.0));
    EXPECT_TRUE(test::near(j.row(1), test::numeric_gradient<3>(psi_rate, p.s), 1e-6));
    EXPECT_TRUE(test::near(j.row(2), test::numeric_gradient<3>(psi_acc, p.s, 1e-5), 1e-5));
    EXPECT_TRUE(test::near(j.row(3), Eigen::RowVector3d(0, 0, 1), 0.0));
    EXPECT_TRUE(test::near(j.row(4), test::numeric_gradient<3>(beta_rate, p.s), 1e-8));
    EXPECT_TRUE(test::near(j.row(5), Eigen::RowVector3d::Zero(), 0.0));
  }
}

TEST(Observability, EojFromAFiltersLinearisationEqualsTheDirectOne) {
  for (const auto& p : test::random_points(50)) {
    const core::InputMatrix g = core::input_matrix(p.s, p.d);
    const core::Linearization lin = core::linearize(p.s, g, p.uf, p.ul);
    const auto direct = core::extended_output_jacobian(p.s, p.uf, p.ul, p.d);
    const auto reused = core::extended_output_jacobian(p.s, g, lin, p.uf, p.ul, p.d);
    EXPECT_TRUE(test::near(reused, direct, 1e-9 * (1.0 + direct.norm())));
  }
}

TEST(Observability, DetJbarIsDeterminantOfRowsZeroOneThree) {
  for (const auto& p : test::random_points(30)) {
    const auto j = core::extended_output_jacobian(p.s, p.uf, p.ul, p.d);
    Eigen::Matrix3d jbar;
    jbar << j.row(0), j.row(1), j.row(3);  // Eq. (12)
    EXPECT_NEAR(core::det_jbar(p.s, p.uf, p.ul, p.d), jbar.determinant(), 1e-12);
  }
}

TEST(Observability, DetJbarVanishesWhenBothMoveStraightInFormation) {
  // Same heading and speed, no turning: psi' = 0 and omega_L = 0 (Sec. III-D).
  const State s(0.5, 2.5, 0.0);
  const core::Velocity u(0.3, 0.0);
  EXPECT_NEAR(core::det_jbar(s, u, u, 0.1), 0.0, 1e-12);
  // Through the Gram matrix, sigma_min resolves down to ~sqrt(eps) sigma_max.
  EXPECT_LT(core::observability(s, u, u, 0.1).sigma_min, 1e-6);
}

TEST(Observability, DetJbarNonZeroWhenLeaderTurns) {
  const State s(0.3, 2.356, 0.0);
  const core::Velocity ul(0.3, 0.39), uf(0.3, 0.39);
  EXPECT_GT(std::abs(core::det_jbar(s, uf, ul, 0.1)), 0.1);
}

TEST(Observability, ClosedFormSigmaMinMatchesSvd) {
  for (const auto& p : test::random_points(50)) {
    const auto j = core::extended_output_jacobian(p.s, p.uf, p.ul, p.d);
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(j);
    EXPECT_NEAR(core::smallest_singular_value(j), svd.singularValues()(2),
                1e-7 * std::max(1.0, svd.singularValues()(0)));
  }
}

TEST(Observability, FullEojSigmaMinIsMinimumOverFollowers) {
  // Block-diagonal EOJ of two followers: its smallest singular value is the
  // smaller of the blocks' (the claim the monitor relies on).
  const auto pts = test::random_points(2, 11);
  Eigen::MatrixXd full = Eigen::MatrixXd::Zero(12, 6);
  full.block<6, 3>(0, 0) = core::extended_output_jacobian(pts[0].s, pts[0].uf, pts[0].ul, 0.1);
  full.block<6, 3>(6, 3) = core::extended_output_jacobian(pts[1].s, pts[1].uf, pts[1].ul, 0.1);
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(full);
  const double per = std::min(core::observability(pts[0].s, pts[0].uf, pts[0].ul, 0.1).sigma_min,
                              core::observability(pts[1].s, pts[1].uf, pts[1].ul, 0.1).sigma_min);
  EXPECT_NEAR(svd.singularValues()(5), per, 1e-9);
}

}  // namespace
}  // namespace formation
