#pragma once
// Estimator consistency (Appendix): the normalised estimation error squared and
// its chi-square acceptance band.

#include <Eigen/Core>

#include "formation/core/model.h"

namespace formation::core {

/// e = s_true - s_hat with psi and beta wrapped to (-pi, pi].
State estimation_error(const State& truth, const State& estimate);

/// eps = e' P^-1 e for one follower (3 dof). P symmetric positive definite.
double nees(const State& error, const Eigen::Matrix3d& p);

/// Two-sided acceptance band [r1, r2] for the mean NEES over `trials` runs of a
/// `dof`-dimensional state: N * mean ~ chi2(N dof), so r = chi2_{a}(N dof) / N
/// with a = (1 -/+ confidence) / 2. For N = 15, dof = 6: [4.376, 7.876].
struct NeesBand {
  double lo = 0.0;
  double hi = 0.0;
  bool contains(double mean_nees) const { return mean_nees >= lo && mean_nees <= hi; }
};
NeesBand nees_band(int trials, int dof, double confidence = 0.95);

}  // namespace formation::core
