// EKF (Eq. 15-16): bank of 3-state filters against the joint 3q-state filter,
// wrapped innovations, Joseph-form covariance, consistency (NEES).
#include "formation/core/ekf.h"

#include <Eigen/Eigenvalues>

#include "formation/core/controller.h"
#include "formation/core/model.h"
#include "formation/core/nees.h"
#include "formation/scenario/scenario.h"
#include "test_support.h"

namespace formation {
namespace {

using core::kPi;
using core::State;
using core::Velocity;

TEST(Ekf, BankEqualsJointFilterWithBlockDiagonalCovariances) {
  core::EkfParams p = test::paper_ekf_params();
  p.range_coordinates = core::RangeCoordinates::kRange;  // the joint filter's
  const std::vector<State> s0 = {State(0.39, 2.183, 1.047), State(0.55, -1.884, 0.524),
                                 State(0.8, 0.3, -0.2)};
  const std::size_t q = s0.size();
  const Eigen::Matrix3d p0 = Eigen::Vector3d(1e-2, 1.1e-2, 1.1e-2).asDiagonal();
  std::vector<core::FollowerEkf> bank;
  Eigen::VectorXd js(3 * q);
  Eigen::MatrixXd jp = Eigen::MatrixXd::Zero(3 * q, 3 * q), jq = jp;
  Eigen::MatrixXd jr = Eigen::MatrixXd::Zero(2 * q, 2 * q);
  for (std::size_t i = 0; i < q; ++i) {
    bank.emplace_back(p, s0[i], p0);
    js.segment<3>(3 * i) = s0[i];
    jp.block<3, 3>(3 * i, 3 * i) = p0;
    jq.block<3, 3>(3 * i, 3 * i) = p.q;
    jr.block<2, 2>(2 * i, 2 * i) = p.r;
  }
  core::JointEkf joint(p.d, p.tc, js, jp, jq, jr);
  const core::FormationController ctrl({p.d, 2.0, 2.0});
  std::vector<State> truth = s0;
  std::mt19937 rng(1);
  std::normal_distribution<double> n(0.0, 0.01);
  for (int k = 0; k < 500; ++k) {
    const Velocity ul(0.3, k < 250 ? 0.0 : kPi / 8);
    Eigen::VectorXd y(2 * q);
    std::vector<Velocity> uf(q);
    for (std::size_t i = 0; i < q; ++i) {
      y.segment<2>(2 * i) = Eigen::Vector2d(truth[i](1) + n(rng), truth[i](2) + n(rng));
      uf[i] = ctrl.command(truth[i], s0[i].head<2>(), core::Setpoint::Zero(), ul);
      truth[i] = core::relative_step(truth[i], uf[i], ul, p.d, p.tc);
    }
    joint.update(y);
    for (std::size_t i = 0; i < q; ++i) bank[i].update(y.segment<2>(2 * i));
    joint.predict(uf, ul);
    for (std::size_t i = 0; i < q; ++i) bank[i].predict(uf[i], ul);
  }
  for (std::size_t i = 0; i < q; ++i) {
    EXPECT_TRUE(test::near(bank[i].state(), joint.state().segment<3>(3 * i), 1e-9));
    EXPECT_TRUE(test::near(bank[i].covariance(), joint.covariance().block<3, 3>(3 * i, 3 * i), 1e-9));
  }
}

/// One update of the EKF written in w = 1 / rho (modified polar coordinates),
/// from s and P in rho: the reference for RangeCoordinates::kInverseRange.
std::pair<State, Eigen::Matrix3d> inverse_range_update(const State& s, const Eigen::Matrix3d& p, const core::Output& y,
                                                       const Eigen::Matrix2d& r) {
  Eigen::Matrix3d t = Eigen::Matrix3d::Identity();  // d(w, psi, beta) / d(rho, psi, beta)
  t(0, 0) = -1.0 / (s(0) * s(0));
  const Eigen::Vector3d sw(1.0 / s(0), s(1), s(2));
  const Eigen::Matrix3d pw = t * p * t.transpose();
  Eigen::Matrix<double, 2, 3> c = Eigen::Matrix<double, 2, 3>::Zero();
  c(0, 1) = c(1, 2) = 1.0;
  const Eigen::Matrix<double, 3, 2> k = pw * c.transpose() * (c * pw * c.transpose() + r).inverse();
  const Eigen::Vector3d sw1 = sw + k * (y - c * sw);
  const Eigen::Matrix3d pw1 = (Eigen::Matrix3d::Identity() - k * c) * pw;
  Eigen::Matrix3d t1 = Eigen::Matrix3d::Identity();  // d(rho, psi, beta) / d(w, psi, beta) at the new w
  t1(0, 0) = -1.0 / (sw1(0) * sw1(0));
  return {State(1.0 / sw1(0), sw1(1), sw1(2)), t1 * pw1 * t1.transpose()};
}

TEST(Ekf, TheInverseRangeUpdateIsTheKalmanUpdateOfOneOverRho) {
  core::EkfParams params = test::paper_ekf_params();
  params.range_coordinates = core::RangeCoordinates::kInverseRange;
  // Correlated P (as after predictions), innovations from small to large, near and far ranges.
  for (double rho : {0.05, 0.3, 2.0})
    for (double dy : {1e-3, 0.02, -0.05}) {
      Eigen::Matrix3d p;
      p << 0.01 * rho * rho, 0.004 * rho, -0.001 * rho, 0.004 * rho, 0.011, 0.002, -0.001 * rho, 0.002, 0.011;
      const State s(rho, 2.0, 0.5);
      const core::Output y(2.0 + dy, 0.5 - 0.5 * dy);
      core::FollowerEkf f(params, s, p);

      f.update(y);

      const auto [s_ref, p_ref] = inverse_range_update(s, p, y, params.r);
      SCOPED_TRACE("rho " + std::to_string(rho) + ", dy " + std::to_string(dy));
      EXPECT_TRUE(test::near(f.state(), s_ref, 1e-12 * std::max(1.0, rho)));
      EXPECT_TRUE(test::near(f.covariance(), p_ref, 1e-12 * p_ref.cwiseAbs().maxCoeff()));
    }
}

TEST(Ekf, TheInverseRangeUpdateMovesTheRangeLessTowardsTheSensorAndMoreAway) {
  // rho' = 1 / (1 / rho - dr / rho^2): dr < 0 gives less than dr, dr > 0 more.
  core::EkfParams inverse = test::paper_ekf_params(), range = inverse;
  inverse.range_coordinates = core::RangeCoordinates::kInverseRange;
  range.range_coordinates = core::RangeCoordinates::kRange;
  Eigen::Matrix3d p = Eigen::Vector3d(1e-2, 1.1e-2, 1.1e-2).asDiagonal();
  p(0, 1) = p(1, 0) = 5e-3;  // a psi innovation moves the range
  for (double dy : {0.02, -0.02}) {
    core::FollowerEkf a(inverse, State(0.4, 2.0, 0.5), p), b(range, State(0.4, 2.0, 0.5), p);

    a.update(core::Output(2.0 + dy, 0.5));
    b.update(core::Output(2.0 + dy, 0.5));

    const double dr_inverse = a.state()(0) - 0.4, dr_range = b.state()(0) - 0.4;
    EXPECT_GT(dr_inverse, dr_range) << dy;  // > for both signs: closer by less, farther by more
    EXPECT_EQ(dr_inverse > 0, dr_range > 0) << dy;
  }
}

TEST(Ekf, BearingsThatSayInfinitelyFarKeepTheRangeWithinItsBound) {
  core::EkfParams params = test::paper_ekf_params();
  params.range_coordinates = core::RangeCoordinates::kInverseRange;
  core::FollowerEkf f(params, State(0.5, 1.0, 0.2), Eigen::Matrix3d::Identity() * 1e-2);
  for (int k = 0; k < 2000; ++k) {  // a frozen camera while both robots drive
    f.update(core::Output(1.0, 0.2));
    f.predict(Velocity(0.3, 0.1), Velocity(0.3, 0.0));
  }
  EXPECT_LE(f.state()(0), params.max_range);
  EXPECT_TRUE(f.covariance_ok());
}

TEST(Ekf, InnovationIsWrappedAcrossPi) {
  core::FollowerEkf f(test::paper_ekf_params(), State(0.5, kPi - 0.01, 0.0), Eigen::Matrix3d::Identity() * 1e-2);
  const core::UpdateResult r = f.update(core::Output(-kPi + 0.01, 0.0));
  ASSERT_EQ(r.status, core::UpdateStatus::kApplied);
  EXPECT_NEAR(r.innovation(0), 0.02, 1e-12);
  EXPECT_NEAR(std::abs(f.state()(1)), kPi, 0.02);
}

TEST(Ekf, CovarianceStaysSymmetricPositiveDefinite) {
  core::FollowerEkf f(test::paper_ekf_params(), State(0.5, 1.0, 0.2), Eigen::Matrix3d::Identity() * 1e-2);
  for (int k = 0; k < 2000; ++k) {
    f.update(core::Output(1.0, 0.2));
    f.predict(Velocity(0.3, 0.1), Velocity(0.3, 0.0));
    const Eigen::Matrix3d& p = f.covariance();
    ASSERT_TRUE(test::near(p, p.transpose(), 0.0));
    ASSERT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(p).eigenvalues().minCoeff(), 0.0);
  }
}

TEST(Ekf, SingularInnovationCovarianceLeavesStateUntouched) {
  core::EkfParams p = test::paper_ekf_params();
  p.r.setZero();
  Eigen::Matrix3d p0 = Eigen::Matrix3d::Zero();
  p0(0, 0) = 1.0;
  core::FollowerEkf f(p, State(0.5, 1.0, 0.2), p0);
  const core::UpdateResult r = f.update(core::Output(1.1, 0.3));
  EXPECT_EQ(r.status, core::UpdateStatus::kSingular);
  EXPECT_TRUE(test::near(f.state(), State(0.5, 1.0, 0.2), 0.0));
}

TEST(Ekf, RangeConvergesWhenLeaderTurns) {
  // The range is observable on curved motion (Sec. III-B): a wrong initial range
  // is corrected from angles alone.
  const core::EkfParams p = test::paper_ekf_params();
  State truth(0.3, 2.356, 0.0);
  core::FollowerEkf f(p, State(0.45, 2.356, 0.0), Eigen::Vector3d(1e-2, 1.1e-2, 1.1e-2).asDiagonal());
  const core::FormationController ctrl({p.d, 6.0, 6.0});
  const Velocity ul(0.3, kPi / 8);
  for (int k = 0; k < 800; ++k) {
    f.update(core::Output(truth(1), truth(2)));
    const Velocity uf = ctrl.command(f.state(), core::Setpoint(0.3, 2.356), core::Setpoint::Zero(), ul);
    truth = core::relative_step(truth, uf, ul, p.d, p.tc);
    f.predict(uf, ul);
  }
  EXPECT_NEAR(f.state()(0), truth(0), 0.01);
}

/// |K_rho|: the range row of the update's gain, P_(rho, y) (C P C' + R)^-1 [m/rad].
double range_gain(const core::FollowerEkf& f) {
  const Eigen::Matrix3d& p = f.covariance();
  const Eigen::Matrix2d s = p.bottomRightCorner<2, 2>() + f.params().r;
  return (p.block<1, 2>(0, 1) * s.inverse()).norm();
}

/// One of the paper's two settings, read off its shipped scenario: its filter,
/// law gains, first follower's formation and the leader on its first curve.
struct PaperSetting {
  core::EkfParams ekf;
  core::ControllerConfig law;
  core::Setpoint desired;
  core::Velocity curve;    ///< the leader's input on the curve
  int curve_steps = 0;     ///< how long the setting's first curve lasts
  int straight_steps = 0;  ///< and the straight tract after it
};

PaperSetting setting_of(const std::string& scenario) {
  const scenario::Scenario sc = scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/" + scenario);
  PaperSetting c{sc.ekf_params(), sc.controller_config(), sc.followers.at(0).desired, core::Velocity::Zero()};
  std::size_t k = 0;
  while (k < sc.steps() && sc.leader_input(k)(1) == 0.0) ++k;  // the straight tract before the curve
  c.curve = sc.leader_input(k);
  for (; k < sc.steps() && sc.leader_input(k)(1) != 0.0; ++k) ++c.curve_steps;
  for (; k < sc.steps() && sc.leader_input(k)(1) == 0.0; ++k) ++c.straight_steps;
  return c;
}

/// The paper's law and filter, exact angles, the follower in formation: the
/// setting's curve, then `steps` more with the leader's omega `then_omega`;
/// |K_rho| at the end.
double range_gain_after_the_curve(const PaperSetting& c, double then_omega, int steps) {
  const core::EkfParams& p = c.ekf;
  State truth(c.desired(0), c.desired(1), 0.0);
  core::FollowerEkf f(p, truth, Eigen::Vector3d(1e-2, 1e-2, 1e-2).asDiagonal());
  const core::FormationController ctrl(c.law);
  for (int k = 0; k < c.curve_steps + steps; ++k) {
    const Velocity ul(c.curve(0), k < c.curve_steps ? c.curve(1) : then_omega);
    f.update(core::Output(truth(1), truth(2)));
    const Velocity uf = ctrl.command(f.state(), c.desired, core::Setpoint::Zero(), ul);
    truth = core::relative_step(truth, uf, ul, p.d, p.tc);
    f.predict(uf, ul);
  }
  return range_gain(f);
}

TEST(Ekf, TheRangeGainFallsOnAStraightTractInBothOfThePapersSettings) {
  // The law cancels the filter's prediction, so the tracking error rho_des -
  // rho_hat is driven only by the update's range correction K_rho nu
  // (docs/model.md, "Process noise"). Where det J = 0 (a straight tract in
  // formation) the prediction no longer correlates rho with psi through
  // d psi_dot / d rho = -det J, only through rho's own dependence on psi, and
  // the gain falls: the straight tract after the first curve of each section
  // (6 s in V-A, 15 s in V-B), against as long again on the curve.
  for (const PaperSetting& c : {setting_of("paper_simulation.pbtxt"), setting_of("paper_experiment.pbtxt")}) {
    const double curve = range_gain_after_the_curve(c, c.curve(1), c.straight_steps);
    const double straight = range_gain_after_the_curve(c, 0.0, c.straight_steps);

    EXPECT_GT(curve, 0.0);
    EXPECT_LT(straight, 0.7 * curve) << straight << " against " << curve << " (Tc " << c.ekf.tc << ")";
    std::printf("Tc %.2f: |K_rho| %.5f on the straight tract against %.5f on the curve (%.2fx)\n", c.ekf.tc, straight,
                curve, straight / curve);
  }
}

TEST(Ekf, GateRefusesAnOutlierAndLeavesTheStateAlone) {
  core::EkfParams p = test::paper_ekf_params();
  p.gate_nis = 13.82;
  core::FollowerEkf f(p, State(0.3, 2.0, 0.5), Eigen::Matrix3d::Identity() * 1e-4);
  const State before = f.state();
  const auto r = f.update(core::Output(2.0 + 0.5, 0.5));  // 0.5 rad off with sigma ~0.014
  EXPECT_EQ(r.status, core::UpdateStatus::kGated);
  EXPECT_GT(r.nis, 13.82);
  EXPECT_EQ(f.state(), before);
  EXPECT_EQ(f.update(core::Output(2.001, 0.499)).status, core::UpdateStatus::kApplied);
}

TEST(Ekf, CovarianceCheckCatchesWhatIsNotPositiveDefinite) {
  core::FollowerEkf f(test::paper_ekf_params(), State(0.3, 2.0, 0.5), Eigen::Matrix3d::Identity() * 1e-2);
  EXPECT_TRUE(f.covariance_ok());
  Eigen::Matrix3d bad = Eigen::Matrix3d::Identity() * 1e-2;
  bad(2, 2) = -1e-3;
  f.reset(State(0.3, 2.0, 0.5), bad);
  EXPECT_FALSE(f.covariance_ok());
  Eigen::Matrix3d asym = Eigen::Matrix3d::Identity() * 1e-2;
  asym(0, 1) = 1e-3;
  f.reset(State(0.3, 2.0, 0.5), asym);
  EXPECT_FALSE(f.covariance_ok());
}

/// A follower re-initialised from one frame (psi, beta exact, the range
/// `range_error` off, P = P0 of the paper) that stands while the leader moves
/// with ul. Returns the step its range settled at (rel_sd 5 %, the
/// estimator's default), `steps` if it did not, and the range error and sd then.
struct Settle {
  int step;
  double error, sd;
};
Settle settle(double psi, double range_error, const Velocity& ul, int steps) {
  State truth(0.6, psi, 0.3);
  core::FollowerEkf f(test::paper_ekf_params(), State(truth(0) + range_error, truth(1), truth(2)),
                      Eigen::Vector3d(1e-2, 1.1e-2, 1.1e-2).asDiagonal());
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 0.0096);  // sqrt(r)
  const Velocity standing = Velocity::Zero();
  int k = 0;
  for (; k < steps && !core::range_settled(f, 0.05); ++k) {
    f.update(core::Output(truth(1) + n(rng), truth(2) + n(rng)));
    f.predict(standing, ul);
    truth = core::relative_step(truth, standing, ul, 0.1, 0.01);
  }
  return {k, std::abs(f.state()(0) - truth(0)), std::sqrt(f.covariance()(0, 0))};
}

TEST(RangeSettled, NotRightAfterAReinitialisationWithP0) {
  const core::FollowerEkf f(test::paper_ekf_params(), State(0.6, 2.356, 0.3), Eigen::Vector3d(1e-2, 1.1e-2, 1.1e-2).asDiagonal());
  EXPECT_FALSE(core::range_settled(f, 0.05));  // sd 0.1 m of 0.6 m
  EXPECT_TRUE(core::range_settled(f, 0.2));
}

TEST(RangeSettled, AStandingFollowersRangeSettlesNearTheTruthWhileTheLeaderTurns) {
  for (double psi : {2.356, 3.1416, 3.927})
    for (double range_error : {-0.05, 0.05}) {
      const Settle s = settle(psi, range_error, Velocity(0.3, kPi / 8), 300);
      SCOPED_TRACE("psi " + std::to_string(psi) + ", range error " + std::to_string(range_error));
      EXPECT_LT(s.step, 120);  // within the estimator's settle_max (1.2 s)
      EXPECT_LT(s.error, 0.09);        // [m], 3 sd at the settle threshold (5 % of 0.6 m)
      EXPECT_LT(s.error, 3.0 * s.sd);  // the filter's own sd is not far off
    }
}

TEST(RangeSettled, NeverWhenNothingMoves) {
  const Settle s = settle(2.356, -0.05, Velocity::Zero(), 300);
  EXPECT_EQ(s.step, 300);  // unobservable: why the estimator also bounds the wait (settle_max)
  EXPECT_GT(s.error, 0.04);
}

}  // namespace
}  // namespace formation
