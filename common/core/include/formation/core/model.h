#pragma once
// Leader-follower kinematic model, Eq. (1)-(2) of Mariottini et al. (T-RO 2009),
// with the frame conventions of docs/model.md.

#include <algorithm>
#include <cmath>

#include <Eigen/Core>

namespace formation::core {

/// Polar leader-follower state s = (rho [m], psi [rad], beta [rad]) (Eq. 2).
using State = Eigen::Vector3d;
/// Output y = (psi, beta) = C s (Eq. 4, 16).
using Output = Eigen::Vector2d;
/// A robot's velocity input (v [m/s], omega [rad/s]).
using Velocity = Eigen::Vector2d;

/// Planar pose in the world frame: position [m], heading theta [rad], CCW.
struct Pose {
  double x = 0.0;
  double y = 0.0;
  double theta = 0.0;
};

/// Unicycle (Eq. 1) integrated exactly over dt [s] for a constant input
/// (zero-order hold): an arc of radius v/omega, or a segment when omega ~ 0.
Pose unicycle_step(const Pose& p, const Velocity& u, double dt);

/// The follower's marker P, d [m] ahead of its centre along its heading.
Eigen::Vector2d marker_position(const Pose& follower, double d);

/// What the two robots' cameras would see of each other at one instant
/// without noise, and the state it comes from (docs/model.md "Frames and
/// state", "Measurements"). Angles wrapped to (-pi, pi].
struct TrueView {
  State state;      ///< s = (rho, psi, beta); psi is the view-angle of the follower's marker
  double xi = 0.0;  ///< view-angle of the follower's centre from the leader [rad, leader's frame]
  double eta = 0.0; ///< view-angle of the leader's centre from the follower [rad, follower's frame]
};

/// The true view between leader and follower (marker d [m] ahead of the
/// follower's centre): one sincos, two atan2 and one hypot, the simulator's
/// per-follower geometry.
TrueView true_view(const Pose& leader, const Pose& follower, double d);

/// s from the two world poses (model.md "Frames and state"); psi and beta wrapped.
State relative_state(const Pose& leader, const Pose& follower, double d);

/// Inverse of relative_state: the follower pose that has state s w.r.t. leader.
Pose follower_pose(const Pose& leader, const State& s, double d);

/// G(s) of Eq. (2), 3x4, for u = (v_F, omega_F, v_L, omega_L).
using InputMatrix = Eigen::Matrix<double, 3, 4>;

/// G(s) (Eq. 2). Requires rho > 0. The only trigonometry of a control cycle:
/// the EKF time update and the controller both take it precomputed.
InputMatrix input_matrix(const State& s, double d);

/// s' = G(s) u (Eq. 2). Requires rho > 0.
State state_derivative(const State& s, const Velocity& u_f, const Velocity& u_l, double d);

/// d(G(s) u)/ds, 3x3, analytic. Requires rho > 0.
Eigen::Matrix3d state_jacobian(const State& s, const Velocity& u_f, const Velocity& u_l, double d);

/// G(s) u and d(G(s) u)/ds at one point, sharing the trigonometry.
struct Linearization {
  State rate;                ///< s' = G(s) u
  Eigen::Matrix3d jacobian;  ///< d(G(s) u)/ds
};
Linearization linearize(const State& s, const Velocity& u_f, const Velocity& u_l, double d);

/// The same from g = input_matrix(s, d), without recomputing it.
Linearization linearize(const State& s, const InputMatrix& g, const Velocity& u_f,
                        const Velocity& u_l);

/// How the model (2) is discretised over one control period (Sec. III-E).
enum class Discretization {
  /// Both robots on their arcs (unicycle_step) with u_F and u_L held over the
  /// period (a zero-order hold, as the executors apply them): exact.
  kExact,
  /// The paper's Euler forward step, s + tc G(s) u. Its O(tc) error is a bias
  /// the filter takes in part for range information (docs/model.md, "Estimator").
  kEuler,
};

/// Gamma(s, u): the relative state one period tc [s] on, and its Jacobian
/// d Gamma / ds (3x3, analytic; for kExact I + tc d(G u)/ds to O(tc^2)).
/// psi and beta wrapped. Requires rho > 0.
struct Transition {
  State next;
  Eigen::Matrix3d jacobian;
};
Transition relative_transition(const State& s, const Velocity& u_f, const Velocity& u_l, double d, double tc,
                               Discretization how = Discretization::kExact);

/// The Euler step from a linearisation already computed at s: s + tc rate, I + tc jacobian.
Transition euler_transition(const State& s, const Linearization& lin, double tc);

/// Gamma(s, u) alone.
State relative_step(const State& s, const Velocity& u_f, const Velocity& u_l, double d, double tc,
                    Discretization how = Discretization::kExact);

/// The view-angle [rad] of world point target as seen from pose, measured from the
/// pose's heading, CCW positive, wrapped (Sec. II-B).
double view_angle(const Pose& from, const Eigen::Vector2d& target);

/// The EKF output y = (psi, beta) [rad] of a follower from the view-angles:
/// psi (the leader's angle to the follower's marker P), xi (the leader's angle
/// to the follower's centre) and eta (the follower's angle to the leader);
/// beta = -xi + eta + pi (eq. 3), both wrapped.
Output output_from_view_angles(double psi, double xi, double eta);

/// A pose a robot can have: finite, within max_abs_position [m] of the origin.
inline bool is_plausible(const Pose& p, double max_abs_position = 1e6) {
  return std::isfinite(p.theta) && std::abs(p.x) <= max_abs_position && std::abs(p.y) <= max_abs_position;
}

/// A velocity u = (v, omega) a robot can have moved with: finite, within its
/// limits v_max [m/s] and omega_max [rad/s], and within max_abs of zero in
/// each component (a limit may be infinite).
inline bool is_plausible(const Velocity& u, double v_max, double omega_max, double max_abs = 1e3) {
  return std::abs(u(0)) <= std::min(v_max, max_abs) && std::abs(u(1)) <= std::min(omega_max, max_abs);
}

/// Ids of what a camera sees (the view-angle protocol, deploy/TOPICS.md): robot
/// j's centre C is 2 j, follower j's marker P is 2 j + 1; j = 0 is the leader.
inline int body_id(int robot) { return 2 * robot; }
inline int marker_id(int robot) { return 2 * robot + 1; }

}  // namespace formation::core
