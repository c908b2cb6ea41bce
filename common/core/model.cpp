#include "formation/core/model.h"

#include <cassert>
#include <cmath>

#include "formation/core/angles.h"

namespace formation::core {

Pose unicycle_step(const Pose& p, const Velocity& u, double dt) {
  const double v = u(0), w = u(1);
  const double th1 = p.theta + w * dt;
  Pose out;
  if (std::abs(w * dt) < 1e-9) {
    // Second-order expansion of the arc: exact to rounding for |w dt| this small.
    const double thm = p.theta + 0.5 * w * dt;
    out.x = p.x + v * dt * std::cos(thm);
    out.y = p.y + v * dt * std::sin(thm);
  } else {
    const double r = v / w;
    out.x = p.x + r * (std::sin(th1) - std::sin(p.theta));
    out.y = p.y - r * (std::cos(th1) - std::cos(p.theta));
  }
  out.theta = wrap_angle(th1);
  return out;
}

Eigen::Vector2d marker_position(const Pose& f, double d) {
  return {f.x + d * std::cos(f.theta), f.y + d * std::sin(f.theta)};
}

double view_angle(const Pose& from, const Eigen::Vector2d& target) {
  return wrap_angle(std::atan2(target.y() - from.y, target.x() - from.x) - from.theta);
}

State relative_state(const Pose& leader, const Pose& follower, double d) {
  const Eigen::Vector2d p = marker_position(follower, d);
  const double dx = p.x() - leader.x, dy = p.y() - leader.y;
  return {std::hypot(dx, dy), wrap_angle(std::atan2(dy, dx) - leader.theta),
          wrap_angle(leader.theta - follower.theta)};
}

Pose follower_pose(const Pose& leader, const State& s, double d) {
  const double theta_f = wrap_angle(leader.theta - s(2));
  const double a = leader.theta + s(1);
  const double px = leader.x + s(0) * std::cos(a), py = leader.y + s(0) * std::sin(a);
  return {px - d * std::cos(theta_f), py - d * std::sin(theta_f), theta_f};
}

InputMatrix input_matrix(const State& s, double d) {
  assert(s(0) > 0.0);
  const double rho = s(0), psi = s(1), gamma = s(2) + s(1);
  const double cg = std::cos(gamma), sg = std::sin(gamma);
  InputMatrix g;
  g << cg, d * sg, -std::cos(psi), 0.0,                    //
      -sg / rho, d * cg / rho, std::sin(psi) / rho, -1.0,  //
      0.0, -1.0, 0.0, 1.0;
  return g;
}

State state_derivative(const State& s, const Velocity& uf, const Velocity& ul, double d) {
  return linearize(s, uf, ul, d).rate;
}

Linearization linearize(const State& s, const Velocity& uf, const Velocity& ul, double d) {
  return linearize(s, input_matrix(s, d), uf, ul);
}

Linearization linearize(const State& s, const InputMatrix& g, const Velocity& uf,
                        const Velocity& ul) {
  const double rho = s(0);
  const double vf = uf(0), wf = uf(1), vl = ul(0);
  // With gamma = beta + psi: A(gamma) = -sin(g) vF + d cos(g) wF and B(psi) = sin(psi) vL
  // make up rho (psi' + wL), and rho' = C(gamma) - cos(psi) vL with dC/dgamma = A.
  // All are entries of G: A = rho (G10 vF + G11 wF), B = rho G12 vL,
  // dA/dgamma = -(G00 vF + G01 wF), dB/dpsi = -G02 vL.
  const double a = rho * (g(1, 0) * vf + g(1, 1) * wf);
  const double b = rho * g(1, 2) * vl;
  const double a_g = -(g(0, 0) * vf + g(0, 1) * wf);
  const double b_p = -g(0, 2) * vl;
  Linearization l;
  l.rate = g.leftCols<2>() * uf + g.rightCols<2>() * ul;
  l.jacobian << 0.0, a + b, a,                               //
      -(a + b) / (rho * rho), (a_g + b_p) / rho, a_g / rho,  //
      0.0, 0.0, 0.0;
  return l;
}

Eigen::Matrix3d state_jacobian(const State& s, const Velocity& uf, const Velocity& ul, double d) {
  return linearize(s, uf, ul, d).jacobian;
}

State euler_step(const State& s, const Velocity& uf, const Velocity& ul, double d, double tc) {
  return euler_step(s, state_derivative(s, uf, ul, d), tc);
}

State euler_step(const State& s, const State& rate, double tc) {
  State n = s + tc * rate;
  n(1) = wrap_angle(n(1));
  n(2) = wrap_angle(n(2));
  return n;
}

Output output_from_view_angles(double psi, double xi, double eta) {
  return Output(wrap_angle(psi), wrap_angle(-xi + eta + kPi));
}

}  // namespace formation::core
