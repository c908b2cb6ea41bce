#include "formation/core/model.h"

#include <cassert>
#include <cmath>

#include "formation/core/angles.h"

namespace formation::core {

Pose unicycle_step(const Pose& p, const Velocity& u, double dt) {
  // The arc of radius v / omega as a chord: length v dt sinc(h), at the mean
  // heading theta + h, h = omega dt / 2; one sincos instead of two.
  const double v = u(0), h = 0.5 * u(1) * dt;
  // Taylor series of sin(h) / h to h^6: exact to rounding for |h| < 0.02
  // (the next term is h^8 / 9! < 1e-19); beyond it the quotient itself.
  const double h2 = h * h;
  const double sinc = std::abs(h) < 0.02 ? 1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0)) : std::sin(h) / h;
  const double chord = v * dt * sinc, mean = p.theta + h;
  Pose out;
  out.x = p.x + chord * std::cos(mean);
  out.y = p.y + chord * std::sin(mean);
  out.theta = wrap_angle(p.theta + 2.0 * h);
  return out;
}

Eigen::Vector2d marker_position(const Pose& f, double d) {
  return {f.x + d * std::cos(f.theta), f.y + d * std::sin(f.theta)};
}

double view_angle(const Pose& from, const Eigen::Vector2d& target) {
  return wrap_angle(std::atan2(target.y() - from.y, target.x() - from.x) - from.theta);
}

TrueView true_view(const Pose& leader, const Pose& follower, double d) {
  const Eigen::Vector2d p = marker_position(follower, d);
  const double mx = p.x() - leader.x, my = p.y() - leader.y;
  // The leader's centre seen from the follower's lies opposite the follower's seen from the leader's.
  const double centres = std::atan2(follower.y - leader.y, follower.x - leader.x);
  TrueView v;
  v.state = State(std::hypot(mx, my), wrap_angle(std::atan2(my, mx) - leader.theta),
                  wrap_angle(leader.theta - follower.theta));
  v.xi = wrap_angle(centres - leader.theta);
  v.eta = wrap_angle(centres + kPi - follower.theta);
  return v;
}

State relative_state(const Pose& leader, const Pose& follower, double d) {
  return true_view(leader, follower, d).state;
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
