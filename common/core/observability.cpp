#include "formation/core/observability.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cassert>
#include <cmath>

namespace formation::core {

namespace {
/// psi_rate_hessian from cos/sin of gamma and psi.
Eigen::Matrix3d psi_rate_hessian(const State& s, double cg, double sg, double cpsi, double spsi, const Velocity& uf,
                                 const Velocity& ul, double d) {
  assert(s(0) > 0.0);
  // psi' = a / rho - wL with a = A(gamma) + B(psi), A = -sin(g) vF + d cos(g) wF,
  // B = sin(psi) vL; A'' = -A and B'' = -B.
  const double rho = s(0);
  const double vf = uf(0), wf = uf(1), vl = ul(0);
  const double a_ = -sg * vf + d * cg * wf;
  const double b = spsi * vl;
  const double a_g = -cg * vf - d * sg * wf;
  const double b_p = cpsi * vl;
  const double r2 = rho * rho;
  Eigen::Matrix3d h;
  h(0, 0) = 2.0 * (a_ + b) / (r2 * rho);
  h(0, 1) = h(1, 0) = -(a_g + b_p) / r2;
  h(0, 2) = h(2, 0) = -a_g / r2;
  h(1, 1) = -(a_ + b) / rho;
  h(1, 2) = h(2, 1) = -a_ / rho;
  h(2, 2) = -a_ / rho;
  return h;
}

/// The EOJ (7) from the linearisation at s and the Hessian of psi' there.
Eigen::Matrix<double, 6, 3> eoj(const Linearization& lin, const Eigen::Matrix3d& hessian) {
  const Eigen::Matrix3d& jf = lin.jacobian;
  const State& f = lin.rate;
  const Eigen::RowVector3d dpsi_rate = jf.row(1);
  // d(psi'') / ds = Hess(psi') f + Jf' grad(psi').
  const Eigen::RowVector3d dpsi_acc = (hessian * f + jf.transpose() * dpsi_rate.transpose()).transpose();
  Eigen::Matrix<double, 6, 3> j = Eigen::Matrix<double, 6, 3>::Zero();
  j(0, 1) = 1.0;
  j.row(1) = dpsi_rate;
  j.row(2) = dpsi_acc;
  j(3, 2) = 1.0;
  // beta' = wL - wF does not depend on s: rows 4 and 5 are zero.
  return j;
}
}  // namespace

Eigen::Matrix3d psi_rate_hessian(const State& s, const Velocity& uf, const Velocity& ul, double d) {
  const double gamma = s(2) + s(1);
  return psi_rate_hessian(s, std::cos(gamma), std::sin(gamma), std::cos(s(1)), std::sin(s(1)), uf, ul, d);
}

double psi_second_derivative(const State& s, const Velocity& uf, const Velocity& ul, double d) {
  const Linearization lin = linearize(s, uf, ul, d);
  return lin.jacobian.row(1).dot(lin.rate);
}

Eigen::Matrix<double, 6, 3> extended_output_jacobian(const State& s, const Velocity& uf,
                                                     const Velocity& ul, double d) {
  return eoj(linearize(s, uf, ul, d), psi_rate_hessian(s, uf, ul, d));
}

Eigen::Matrix<double, 6, 3> extended_output_jacobian(const State& s, const InputMatrix& g, const Linearization& lin,
                                                     const Velocity& uf, const Velocity& ul, double d) {
  // G's entries hold the trigonometry: G00 = cos(gamma), G10 = -sin(gamma)/rho, G02 = -cos(psi), G12 = sin(psi)/rho.
  const double rho = s(0);
  return eoj(lin, psi_rate_hessian(s, g(0, 0), -rho * g(1, 0), -g(0, 2), rho * g(1, 2), uf, ul, d));
}

double det_jbar(const State& s, const Velocity& uf, const Velocity& ul, double d) {
  return det_jbar_from_rate(s, state_derivative(s, uf, ul, d), ul);
}

double smallest_singular_value(const Eigen::Matrix<double, 6, 3>& j) {
  const Eigen::Matrix3d gram = j.transpose() * j;
  // computeDirect is Eigen's closed-form 3x3 symmetric solver (trigonometric).
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(gram, Eigen::EigenvaluesOnly);
  return std::sqrt(std::max(0.0, es.eigenvalues()(0)));
}

ObservabilityReport observability(const State& s, const Velocity& uf, const Velocity& ul,
                                  double d) {
  return {det_jbar(s, uf, ul, d),
          smallest_singular_value(extended_output_jacobian(s, uf, ul, d))};
}

}  // namespace formation::core
