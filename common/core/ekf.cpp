#include "formation/core/ekf.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cassert>
#include <cmath>

#include "formation/core/angles.h"

namespace formation::core {

FollowerEkf::FollowerEkf(const EkfParams& params, const State& s0, const Eigen::Matrix3d& p0)
    : params_(params) {
  assert(params.tc > 0.0);
  reset(s0, p0);
}

void FollowerEkf::reset(const State& s0, const Eigen::Matrix3d& p0) {
  s_ = s0;
  normalize();
  p_ = p0;
}

void FollowerEkf::normalize() {
  s_(0) = std::clamp(s_(0), params_.min_range, params_.max_range);
  s_(1) = wrap_angle(s_(1));
  s_(2) = wrap_angle(s_(2));
}

Linearization FollowerEkf::predict(const Velocity& u_f, const Velocity& u_l) {
  return predict(input_matrix(s_, params_.d), u_f, u_l);
}

Linearization FollowerEkf::predict(const InputMatrix& g, const Velocity& u_f,
                                   const Velocity& u_l) {
  const double tc = params_.tc;
  const Linearization lin = linearize(s_, g, u_f, u_l);
  const Transition t = params_.discretization == Discretization::kEuler
                           ? euler_transition(s_, lin, tc)
                           : relative_transition(s_, u_f, u_l, params_.d, tc);  // Gamma(s, u), Sec. III-E
  s_ = t.next;
  normalize();
  p_ = t.jacobian * p_ * t.jacobian.transpose() + (tc * tc) * params_.q;
  p_ = (0.5 * (p_ + p_.transpose())).eval();  // eval: the transpose aliases p_
  return lin;
}

UpdateResult FollowerEkf::update(const Output& y) { return update(y, params_.r); }

UpdateResult FollowerEkf::update(const Output& y, const Eigen::Matrix2d& r) {
  UpdateResult res;
  // C = [0 1 0; 0 0 1] (16): C s = s.tail<2>(), P C' = P.rightCols<2>().
  res.innovation << wrap_angle(y(0) - s_(1)), wrap_angle(y(1) - s_(2));
  const Eigen::Matrix2d s = p_.bottomRightCorner<2, 2>() + r;
  // 2x2 SPD test and inverse in closed form (the general solvers cost more here).
  const double det = s(0, 0) * s(1, 1) - s(0, 1) * s(1, 0);
  if (!(s(0, 0) > 0.0) || !(det > 0.0) || !std::isfinite(det)) {
    res.status = UpdateStatus::kSingular;
    return res;
  }
  Eigen::Matrix2d s_inv;
  s_inv << s(1, 1), -s(0, 1), -s(1, 0), s(0, 0);
  s_inv /= det;
  const Eigen::Matrix<double, 3, 2> k = p_.rightCols<2>() * s_inv;
  res.nis = res.innovation.dot(s_inv * res.innovation);
  if (params_.gate_nis > 0.0 && !(res.nis <= params_.gate_nis)) {
    res.status = UpdateStatus::kGated;
    return res;
  }
  const double rho = s_(0);
  const Eigen::Vector3d ds = k * res.innovation;
  s_ += ds;
  bool inverse = false;
  if (params_.range_coordinates == RangeCoordinates::kInverseRange) {
    const double w = 1.0 / rho - ds(0) / (rho * rho);  // w' = w + K_w nu, K_w = -K_rho / rho^2
    inverse = w > 0.0 && std::isfinite(w);
    if (inverse) s_(0) = 1.0 / w;
  }
  normalize();
  // Joseph form (I - K C) P (I - K C)' + K R K': stays symmetric positive definite.
  Eigen::Matrix3d ikc = Eigen::Matrix3d::Identity();
  ikc.rightCols<2>() -= k;
  p_ = ikc * p_ * ikc.transpose() + k * r * k.transpose();
  if (inverse) {
    // P_w = T P T', T = diag(-1 / rho^2, 1, 1), carried back to rho at the new estimate: rho's row and
    // column scaled by (rho' / rho)^2.
    const double scale2 = (s_(0) / rho) * (s_(0) / rho);
    p_.row(0) *= scale2;
    p_.col(0) *= scale2;
  }
  p_ = (0.5 * (p_ + p_.transpose())).eval();  // eval: the transpose aliases p_
  return res;
}

bool FollowerEkf::covariance_ok() const {
  if (!p_.allFinite()) return false;
  const double scale = p_.cwiseAbs().maxCoeff();
  if ((p_ - p_.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) return false;
  const double m1 = p_(0, 0), m2 = p_(0, 0) * p_(1, 1) - p_(0, 1) * p_(1, 0);
  return m1 > 0.0 && m2 > 0.0 && p_.determinant() > 0.0;
}

JointEkf::JointEkf(double d, double tc, Eigen::VectorXd s0, Eigen::MatrixXd p0, Eigen::MatrixXd q, Eigen::MatrixXd r,
                   Discretization how)
    : d_(d), tc_(tc), how_(how), s_(std::move(s0)), p_(std::move(p0)), q_(std::move(q)), r_(std::move(r)) {
  const Eigen::Index n = s_.size();
  assert(n % 3 == 0 && p_.rows() == n && q_.rows() == n && r_.rows() == 2 * n / 3);
  c_ = Eigen::MatrixXd::Zero(2 * n / 3, n);
  for (Eigen::Index i = 0; i < n / 3; ++i) {
    c_(2 * i, 3 * i + 1) = 1.0;
    c_(2 * i + 1, 3 * i + 2) = 1.0;
  }
}

void JointEkf::predict(const std::vector<Velocity>& u_f, const Velocity& u_l) {
  const Eigen::Index n = s_.size();
  assert(static_cast<Eigen::Index>(u_f.size()) * 3 == n);
  Eigen::MatrixXd a = Eigen::MatrixXd::Identity(n, n);
  for (Eigen::Index i = 0; i < n / 3; ++i) {
    const Transition t = relative_transition(s_.segment<3>(3 * i), u_f[i], u_l, d_, tc_, how_);
    a.block<3, 3>(3 * i, 3 * i) = t.jacobian;
    s_.segment<3>(3 * i) = t.next;
  }
  p_ = a * p_ * a.transpose() + (tc_ * tc_) * q_;
  p_ = (0.5 * (p_ + p_.transpose())).eval();  // eval: the transpose aliases p_
}

void JointEkf::update(const Eigen::VectorXd& y) {
  const Eigen::Index n = s_.size();
  Eigen::VectorXd nu = y - c_ * s_;
  for (Eigen::Index i = 0; i < nu.size(); ++i) nu(i) = wrap_angle(nu(i));
  const Eigen::MatrixXd s = c_ * p_ * c_.transpose() + r_;
  const Eigen::MatrixXd k = p_ * c_.transpose() * s.inverse();
  s_ += k * nu;
  for (Eigen::Index i = 0; i < n / 3; ++i) {
    s_(3 * i + 1) = wrap_angle(s_(3 * i + 1));
    s_(3 * i + 2) = wrap_angle(s_(3 * i + 2));
  }
  const Eigen::MatrixXd ikc = Eigen::MatrixXd::Identity(n, n) - k * c_;
  p_ = ikc * p_ * ikc.transpose() + k * r_ * k.transpose();
  p_ = (0.5 * (p_ + p_.transpose())).eval();  // eval: the transpose aliases p_
}

bool range_settled(const FollowerEkf& f, double rel_sd) {
  assert(rel_sd > 0.0 && rel_sd <= 1.0);
  return std::sqrt(f.covariance()(0, 0)) <= rel_sd * f.state()(0);
}

}  // namespace formation::core
