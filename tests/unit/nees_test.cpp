// NEES and its chi-square band (Appendix); the filter's consistency on the
// discrete model it assumes.
#include "formation/core/nees.h"

#include <Eigen/Cholesky>
#include <iostream>

#include "formation/core/controller.h"
#include "formation/core/ekf.h"
#include "test_support.h"

namespace formation {
namespace {

using core::kPi;
using core::State;
using core::Velocity;

TEST(NeesBand, PaperValuesForFifteenTrialsSixStates) {
  const core::NeesBand b = core::nees_band(15, 6);
  EXPECT_NEAR(b.lo, 4.376, 1e-3);
  EXPECT_NEAR(b.hi, 7.876, 1e-3);
}

TEST(NeesBand, NarrowsAroundDofWithMoreTrials) {
  const core::NeesBand b = core::nees_band(1000, 3);
  EXPECT_LT(b.lo, 3.0);
  EXPECT_GT(b.hi, 3.0);
  EXPECT_LT(b.hi - b.lo, 0.5);
}

TEST(Nees, WrapsAngleErrors) {
  const State e = core::estimation_error(State(1.0, kPi - 0.1, -kPi + 0.1), State(0.9, -kPi + 0.1, kPi - 0.1));
  EXPECT_TRUE(test::near(e, State(0.1, -0.2, 0.2), 1e-12));
  EXPECT_NEAR(core::nees(e, Eigen::Matrix3d::Identity() * 0.01), (0.01 + 0.04 + 0.04) / 0.01, 1e-9);
}

TEST(Nees, EqualsTheQuadraticFormOfTheInverseForAnyCovariance) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n;
  for (int i = 0; i < 50; ++i) {
    Eigen::Matrix3d a;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) a(r, c) = n(rng);
    // SPD with correlations and spread scales (range in m, angles in rad).
    const Eigen::Matrix3d s = Eigen::Vector3d(1e-2, 1.0, 3.0).asDiagonal() * a;
    const Eigen::Matrix3d p = s * s.transpose() + 1e-6 * Eigen::Matrix3d::Identity();
    const State e(n(rng) * 0.1, n(rng), n(rng));
    const double expected = e.dot(p.llt().solve(e));
    EXPECT_NEAR(core::nees(e, p), expected, 1e-9 * std::max(1.0, expected)) << "case " << i;
  }
}

/// Monte Carlo on the filter's own model: truth s(k+1) = Gamma(s, u) + tc z,
/// z ~ N(0, Q), y = C s + v, s_hat(0) - s(0) ~ N(0, P0). Returns, per step, the
/// trial-mean of the joint NEES of q = 2 followers.
std::vector<double> mean_nees(double omega_l, int trials, int steps, unsigned seed) {
  const core::EkfParams p = test::paper_ekf_params();
  const Eigen::Matrix3d p0 = Eigen::Vector3d(1e-2, 1.1e-2, 1.1e-2).asDiagonal();
  const core::FormationController ctrl({p.d, 6.0, 6.0});
  const std::vector<State> s0 = {State(0.3, 3 * kPi / 4, 0.0), State(0.3, -3 * kPi / 4, 0.0)};
  const Eigen::Matrix3d lq = (p.q * p.tc * p.tc).llt().matrixL();
  const Eigen::Matrix3d lp = p0.llt().matrixL();
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  auto draw = [&](const Eigen::Matrix3d& l) { return State(l * State(n(rng), n(rng), n(rng))); };
  std::vector<double> mean(steps, 0.0);
  const Velocity ul(0.3, omega_l);
  for (int t = 0; t < trials; ++t) {
    std::vector<State> truth = s0;
    std::vector<core::FollowerEkf> f;
    for (const State& s : s0) f.emplace_back(p, s + draw(lp), p0);
    for (int k = 0; k < steps; ++k) {
      for (std::size_t i = 0; i < truth.size(); ++i) {
        const core::Output y(truth[i](1) + std::sqrt(p.r(0, 0)) * n(rng), truth[i](2) + std::sqrt(p.r(0, 0)) * n(rng));
        f[i].update(y);
        mean[k] += core::nees(core::estimation_error(truth[i], f[i].state()), f[i].covariance()) / trials;
        const Velocity uf = ctrl.command(f[i].state(), s0[i].head<2>(), core::Setpoint::Zero(), ul);
        truth[i] = core::relative_step(truth[i], uf, ul, p.d, p.tc) + draw(lq);
        f[i].predict(uf, ul);
      }
    }
  }
  return mean;
}

TEST(Consistency, MeanNeesInBandOnCurvedPathAndAboveOnStraight) {
  const int trials = 30, steps = 2000, settle = 100;  // 20 s; skip the first second
  const core::NeesBand band = core::nees_band(trials, 6);
  const std::vector<double> curved = mean_nees(kPi / 8, trials, steps, 1);
  const std::vector<double> straight = mean_nees(0.0, trials, steps, 2);
  int in_band = 0, above_curved = 0, above_straight = 0;
  for (int k = settle; k < steps; ++k) {
    in_band += band.contains(curved[k]);
    above_curved += curved[k] > band.hi;
    above_straight += straight[k] > band.hi;
  }
  const double n = steps - settle;
  std::cout << "curved: " << in_band / n << " in band, " << above_curved / n
            << " above; straight: " << above_straight / n << " above\n";
  EXPECT_GE(in_band / n, 0.80) << "curved in band " << in_band / n;
  EXPECT_GT(above_straight, above_curved)
      << "above band: straight " << above_straight / n << ", curved " << above_curved / n;
}

}  // namespace
}  // namespace formation
