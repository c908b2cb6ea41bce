#pragma once
// Observability monitor of Sec. III: the extended output Jacobian (EOJ, Eq. 7/14)
// and the sufficient condition det(Jbar) != 0 (Eq. 12-13).
//
// The input u is treated as constant over the differentiation (the EOJ of a
// piecewise-constant input). With q followers the full EOJ is block diagonal
// (each follower's outputs depend on its own state only, given u_L), so its
// smallest singular value is the minimum of the per-follower ones.

#include <Eigen/Core>

#include "formation/core/model.h"

namespace formation::core {

/// The 6x3 EOJ of one follower, rows d y1, d y1', d y1'', d y2, d y2', d y2''
/// with y = (psi, beta) (Eq. 14). Requires rho > 0.
Eigen::Matrix<double, 6, 3> extended_output_jacobian(const State& s, const Velocity& u_f,
                                                     const Velocity& u_l, double d);

/// The same from what a filter's time update already has at s: g =
/// input_matrix(s, d) and lin = linearize(s, g, u_f, u_l) (no trigonometry).
Eigen::Matrix<double, 6, 3> extended_output_jacobian(const State& s, const InputMatrix& g, const Linearization& lin,
                                                     const Velocity& u_f, const Velocity& u_l, double d);

/// Hessian of psi'(s) = [G(s)u]_2 with respect to s, 3x3, analytic.
Eigen::Matrix3d psi_rate_hessian(const State& s, const Velocity& u_f, const Velocity& u_l,
                                 double d);

/// psi''(s) = d psi'/ds . G(s)u, the second time derivative of y1 at constant u.
double psi_second_derivative(const State& s, const Velocity& u_f, const Velocity& u_l, double d);

/// det(Jbar) = (psi' + omega_L) / rho (Eq. 13), [1/s/m]. ~0 when rho is not
/// locally weakly observable (both robots on straight paths, Sec. III-D).
double det_jbar(const State& s, const Velocity& u_f, const Velocity& u_l, double d);

/// det(Jbar) from an already computed rate s' = G(s) u (e.g. FollowerEkf::predict's).
inline double det_jbar_from_rate(const State& s, const State& rate, const Velocity& u_l) {
  return (rate(1) + u_l(1)) / s(0);
}

/// Smallest singular value of a 6x3 matrix, in closed form (the eigenvalues of
/// the 3x3 Gram matrix J'J by the trigonometric method; no iterative SVD).
/// Resolution: about sqrt(machine eps) times the largest singular value.
double smallest_singular_value(const Eigen::Matrix<double, 6, 3>& j);

/// What the monitor reports for one follower.
struct ObservabilityReport {
  double det_jbar = 0.0;   ///< Eq. (13)
  double sigma_min = 0.0;  ///< smallest singular value of the 6x3 EOJ
};

ObservabilityReport observability(const State& s, const Velocity& u_f, const Velocity& u_l,
                                  double d);

}  // namespace formation::core
