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

Transition euler_transition(const State& s, const Linearization& lin, double tc) {
  Transition t;
  t.next = s + tc * lin.rate;
  t.next(1) = wrap_angle(t.next(1));
  t.next(2) = wrap_angle(t.next(2));
  t.jacobian = Eigen::Matrix3d::Identity() + tc * lin.jacobian;
  return t;
}

Transition relative_transition(const State& s, const Velocity& uf, const Velocity& ul, double d, double tc,
                               Discretization how) {
  assert(s(0) > 0.0);
  if (how == Discretization::kEuler) return euler_transition(s, linearize(s, uf, ul, d), tc);
  // In the leader's frame at step k: the follower's pose from s, both robots
  // one arc on, s(k + 1) read off the two new poses as true_view does.
  const Pose l0{0.0, 0.0, 0.0};
  const Pose f0 = follower_pose(l0, s, d), l1 = unicycle_step(l0, ul, tc), f1 = unicycle_step(f0, uf, tc);
  const double c1 = std::cos(f1.theta), s1 = std::sin(f1.theta);
  const double dx = f1.x + d * c1 - l1.x, dy = f1.y + d * s1 - l1.y;
  const double rho2 = dx * dx + dy * dy, rho = std::sqrt(rho2);
  Transition t;
  t.next = State(rho, wrap_angle(std::atan2(dy, dx) - l1.theta), wrap_angle(l1.theta - f1.theta));
  // The chain rule through the three maps: s -> f0 -> f1 -> s(k + 1) (l1 does not depend on s).
  const double cp = std::cos(s(1)), sp = std::sin(s(1)), c0 = std::cos(f0.theta), s0 = std::sin(f0.theta);
  Eigen::Matrix3d pose_of_state;             // d f0 / d(rho, psi, beta), f0.theta = -beta
  pose_of_state << cp, -s(0) * sp, -d * s0,  //
      sp, s(0) * cp, d * c0,                 //
      0.0, 0.0, -1.0;
  Eigen::Matrix3d arc = Eigen::Matrix3d::Identity();  // d f1 / d f0: the chord turns with the heading
  arc(0, 2) = -(f1.y - f0.y);
  arc(1, 2) = f1.x - f0.x;
  const double mx = -d * s1, my = d * c1;                          // d marker / d theta_f1
  Eigen::Matrix3d state_of_pose;                                   // d s(k + 1) / d f1
  state_of_pose << dx / rho, dy / rho, (dx * mx + dy * my) / rho,  //
      -dy / rho2, dx / rho2, (dx * my - dy * mx) / rho2,           //
      0.0, 0.0, -1.0;
  t.jacobian = state_of_pose * arc * pose_of_state;
  return t;
}

State relative_step(const State& s, const Velocity& uf, const Velocity& ul, double d, double tc, Discretization how) {
  return relative_transition(s, uf, ul, d, tc, how).next;
}

Output output_from_view_angles(double psi, double xi, double eta) {
  return Output(wrap_angle(psi), wrap_angle(-xi + eta + kPi));
}

}  // namespace formation::core
