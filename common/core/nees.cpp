#include "formation/core/nees.h"

#include <boost/math/distributions/chi_squared.hpp>
#include <cassert>

#include "formation/core/angles.h"

namespace formation::core {

State estimation_error(const State& truth, const State& estimate) {
  return {truth(0) - estimate(0), wrap_angle(truth(1) - estimate(1)),
          wrap_angle(truth(2) - estimate(2))};
}

double nees(const State& e, const Eigen::Matrix3d& p) {
  // e' P^-1 e = e' adj(P) e / det(P) with P symmetric (SPD by contract): six
  // cofactors and one division, a third of what forming the inverse costs.
  const double a = p(0, 0), b = p(0, 1), c = p(0, 2), d = p(1, 1), f = p(1, 2), g = p(2, 2);
  const double c00 = d * g - f * f, c01 = c * f - b * g, c02 = b * f - c * d;
  const double c11 = a * g - c * c, c12 = b * c - a * f, c22 = a * d - b * b;
  const double det = a * c00 + b * c01 + c * c02;
  const double x = e(0), y = e(1), z = e(2);
  return (c00 * x * x + c11 * y * y + c22 * z * z + 2.0 * (c01 * x * y + c02 * x * z + c12 * y * z)) / det;
}

NeesBand nees_band(int trials, int dof, double confidence) {
  assert(trials > 0 && dof > 0 && confidence > 0.0 && confidence < 1.0);
  const boost::math::chi_squared dist(static_cast<double>(trials) * dof);
  const double alpha = 1.0 - confidence;
  return {boost::math::quantile(dist, alpha / 2.0) / trials,
          boost::math::quantile(dist, 1.0 - alpha / 2.0) / trials};
}

}  // namespace formation::core
