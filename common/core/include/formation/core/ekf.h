#pragma once
// Extended Kalman filter of Sec. III-E, Eq. (15)-(16): the model discretised exactly
// under a zero-order hold (relative_transition; the paper writes the Euler step),
// analytic Jacobian, wrapped angle innovations, Joseph-form update, the range
// corrected in rho (the paper's) or in 1 / rho (RangeCoordinates).
//
// The leader runs one FollowerEkf per follower (a bank of 3-state filters); with
// block-diagonal P0, Q and R this is exactly the joint 3q-state filter of the paper
// (JointEkf below, kept as the reference; tests/unit/ekf_test.cpp shows the equality).

#include <Eigen/Core>
#include <vector>

#include "formation/core/model.h"

namespace formation::core {

/// The coordinate in which a measurement update corrects the range (the
/// prediction is the same in both: a covariance carried through a change of
/// coordinates evaluated at the same points is the same covariance).
enum class RangeCoordinates {
  /// rho itself: rho += K_rho nu (the paper's filter).
  kRange,
  /// w = 1 / rho, the inverse range of bearing-only tracking's modified polar
  /// coordinates (Aidala and Hammel, IEEE TAC 1983): w += K_w nu with
  /// K_w = -K_rho / rho^2, so rho' = 1 / (1 / rho - K_rho nu / rho^2), and P's
  /// rho row and column scaled by (rho' / rho)^2. psi' = (.) w is linear in w
  /// where it is not in rho, so the update overshoots less from a wrong range
  /// (docs/model.md, "Estimator"). A correction that would leave w <= 0 (the
  /// range beyond infinity) is made in rho instead.
  kInverseRange,
};

/// Filter parameters. Q is the covariance of the continuous process noise z of
/// (15); the per-step covariance is tc^2 Q (model.md). R is the covariance of the
/// output noise v of (16), y = (psi, beta), rad^2.
struct EkfParams {
  double d = 0.1;           ///< marker offset [m], > 0 not required by the filter
  double tc = 0.01;         ///< sampling period [s], > 0
  Eigen::Matrix3d q = Eigen::Matrix3d::Identity() * 1e-5;
  Eigen::Matrix2d r = Eigen::Matrix2d::Identity() * 1e-4;
  double min_range = 1e-3;  ///< rho is kept >= this [m] so G(s) stays defined
  /// rho is kept <= this [m]: bearings that stop changing while the robots move
  /// (a frozen camera) say "infinitely far", which the inverse range follows.
  double max_range = 100.0;
  /// Chi-square gate on the innovation: a measurement whose NIS (2 dof)
  /// exceeds it is not fused (an outlier: a mis-associated blob, a glitch).
  /// 0: no gate. 13.82 is the 99.9% quantile.
  double gate_nis = 0.0;
  Discretization discretization = Discretization::kExact;  ///< of the prediction Gamma
  RangeCoordinates range_coordinates = RangeCoordinates::kInverseRange;  ///< of the update's range correction
};

/// Outcome of one measurement update.
enum class UpdateStatus {
  kApplied,        ///< the measurement was fused
  kSingular,       ///< innovation covariance not positive definite: state untouched
  kGated,          ///< NIS beyond EkfParams::gate_nis: not fused, state untouched
};

struct UpdateResult {
  UpdateStatus status = UpdateStatus::kApplied;
  Output innovation = Output::Zero();  ///< y - C s_hat, angles wrapped [rad]
  double nis = 0.0;                    ///< innovation' S^-1 innovation
};

/// 3-state EKF for one follower, s = (rho, psi, beta).
class FollowerEkf {
 public:
  FollowerEkf() = default;
  /// s0 = s_hat(0|-1), p0 = P(0|-1) (symmetric positive definite).
  FollowerEkf(const EkfParams& params, const State& s0, const Eigen::Matrix3d& p0);

  /// Time update over one period with the input u(k) = (u_f, u_l) applied on
  /// [k Tc, (k+1) Tc): s <- Gamma(s, u), P <- A P A' + tc^2 Q, with A = d Gamma / ds
  /// of params().discretization (relative_transition: exact under a zero-order
  /// hold by default; I + tc d(G u)/ds for the paper's Euler step).
  /// Returns the model's linearisation at the pre-update state (s' there feeds
  /// the observability monitor, Eq. 13, without recomputing it).
  Linearization predict(const Velocity& u_f, const Velocity& u_l);

  /// The same with g = input_matrix(state(), params().d) already computed (the
  /// controller needs it too). g must belong to the current state.
  Linearization predict(const InputMatrix& g, const Velocity& u_f, const Velocity& u_l);

  /// Measurement update with y = (psi, beta) [rad] (Eq. 16).
  UpdateResult update(const Output& y);

  /// Measurement update with an explicit output covariance r for this sample.
  UpdateResult update(const Output& y, const Eigen::Matrix2d& r);

  void reset(const State& s0, const Eigen::Matrix3d& p0);

  /// Whether the covariance is what it must be: finite, symmetric (to 1e-9
  /// relative) and positive definite (leading minors > 0). The filter keeps it
  /// so (Joseph form, symmetrised); a false here is a numerical failure the
  /// caller handles (e.g. reset from fresh measurements).
  bool covariance_ok() const;

  const State& state() const { return s_; }
  const Eigen::Matrix3d& covariance() const { return p_; }
  const EkfParams& params() const { return params_; }

 private:
  /// Keeps s in its domain: rho >= min_range, psi and beta wrapped.
  void normalize();

  EkfParams params_;
  State s_ = State(1.0, 0.0, 0.0);
  Eigen::Matrix3d p_ = Eigen::Matrix3d::Identity();
};

/// Whether the range of a filter started with it unobserved (P = P0 after a
/// re-initialisation from one frame, which gives psi and beta only) is now
/// known well enough to act on: sqrt(P(0,0)) <= rel_sd * rho_hat, rel_sd in
/// (0, 1]. The range becomes observable only through relative motion
/// (det J = (psi_dot + omega_L) / rho, Eq. 14): with nothing moving it never settles.
bool range_settled(const FollowerEkf& f, double rel_sd);

/// The paper's joint EKF over all q followers: 3q states, 2q outputs, general
/// dense algebra (no use of the block structure), its updates in range
/// coordinates (RangeCoordinates::kRange). Reference implementation.
class JointEkf {
 public:
  /// s0: 3q, p0: 3q x 3q, q: 3q x 3q (continuous), r: 2q x 2q.
  JointEkf(double d, double tc, Eigen::VectorXd s0, Eigen::MatrixXd p0, Eigen::MatrixXd q, Eigen::MatrixXd r,
           Discretization how = Discretization::kExact);

  /// u_f holds one Velocity per follower; u_l is the leader input.
  void predict(const std::vector<Velocity>& u_f, const Velocity& u_l);
  /// y = (psi_1, beta_1, ..., psi_q, beta_q).
  void update(const Eigen::VectorXd& y);

  const Eigen::VectorXd& state() const { return s_; }
  const Eigen::MatrixXd& covariance() const { return p_; }

 private:
  double d_, tc_;
  Discretization how_;
  Eigen::VectorXd s_;
  Eigen::MatrixXd p_, q_, r_, c_;
};

}  // namespace formation::core
