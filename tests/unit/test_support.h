#pragma once
// Helpers for the unit tests: finite differences (central, step h) and
// tolerance-based matrix comparison, in the manner of manif's common_tester.

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <random>

#include "formation/core/angles.h"
#include "formation/core/ekf.h"
#include "formation/core/model.h"

namespace formation::test {

/// The filter of the paper's simulation (Sec. V-A): d = 0.1 m, Tc = 10 ms,
/// Q = diag(3e-5, r, r), R = diag(r, r), r = 0.9187e-4 rad^2 (sigma 0.55 deg).
inline core::EkfParams paper_ekf_params() {
  core::EkfParams p;
  p.d = 0.1;
  p.tc = 0.01;
  const double r = 0.9187e-4;
  p.q = Eigen::Vector3d(3e-5, r, r).asDiagonal();
  p.r = Eigen::Vector2d(r, r).asDiagonal();
  return p;
}

/// Central-difference Jacobian of f: R^n -> R^m at x.
template <int M, int N, typename F>
Eigen::Matrix<double, M, N> numeric_jacobian(F f, const Eigen::Matrix<double, N, 1>& x,
                                             double h = 1e-6) {
  Eigen::Matrix<double, M, N> j;
  for (int c = 0; c < N; ++c) {
    Eigen::Matrix<double, N, 1> xp = x, xm = x;
    xp(c) += h;
    xm(c) -= h;
    j.col(c) = (f(xp) - f(xm)) / (2.0 * h);
  }
  return j;
}

/// Gradient (as a row) of a scalar function.
template <int N, typename F>
Eigen::Matrix<double, 1, N> numeric_gradient(F f, const Eigen::Matrix<double, N, 1>& x,
                                             double h = 1e-6) {
  auto wrapped = [&](const Eigen::Matrix<double, N, 1>& y) {
    return Eigen::Matrix<double, 1, 1>(f(y));
  };
  return numeric_jacobian<1, N>(wrapped, x, h);
}

/// gtest predicate: |a - b|_max <= tol.
template <typename A, typename B>
::testing::AssertionResult near(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b,
                                double tol) {
  const double err = (a - b).cwiseAbs().maxCoeff();
  if (err <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "max |a - b| = " << err << " > " << tol << "\na =\n"
                                       << a << "\nb =\n"
                                       << b;
}

/// Random states, inputs and robot parameters away from the singularity rho = 0.
struct RandomPoint {
  core::State s;
  core::Velocity uf, ul;
  double d;
};

inline std::vector<RandomPoint> random_points(int n, unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> rho(0.2, 3.0), ang(-core::kPi, core::kPi),
      v(-0.5, 0.5), w(-1.0, 1.0), dd(0.05, 0.3);
  std::vector<RandomPoint> out;
  for (int i = 0; i < n; ++i)
    out.push_back({core::State(rho(rng), ang(rng), ang(rng)), core::Velocity(v(rng), w(rng)),
                   core::Velocity(v(rng), w(rng)), dd(rng)});
  return out;
}

}  // namespace formation::test
