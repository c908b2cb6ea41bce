#include "formation/core/nees.h"

#include <Eigen/LU>
#include <boost/math/distributions/chi_squared.hpp>
#include <cassert>

#include "formation/core/angles.h"

namespace formation::core {

State estimation_error(const State& truth, const State& estimate) {
  return {truth(0) - estimate(0), wrap_angle(truth(1) - estimate(1)),
          wrap_angle(truth(2) - estimate(2))};
}

double nees(const State& e, const Eigen::Matrix3d& p) {
  // Fixed-size 3x3 inverse is closed form (cofactors); P is SPD by contract.
  return e.dot(p.inverse() * e);
}

NeesBand nees_band(int trials, int dof, double confidence) {
  assert(trials > 0 && dof > 0 && confidence > 0.0 && confidence < 1.0);
  const boost::math::chi_squared dist(static_cast<double>(trials) * dof);
  const double alpha = 1.0 - confidence;
  return {boost::math::quantile(dist, alpha / 2.0) / trials,
          boost::math::quantile(dist, 1.0 - alpha / 2.0) / trials};
}

}  // namespace formation::core
