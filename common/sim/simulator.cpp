#include "formation/sim/simulator.h"

#include <boost/random/normal_distribution.hpp>
#include <chrono>
#include <random>

#include "formation/core/angles.h"
#include "formation/core/controller.h"
#include "formation/core/ekf.h"
#include "formation/core/observability.h"

namespace formation::sim {

std::optional<std::string> SimOptions::validate() const {
  if (trials < 1) return "trials must be >= 1";
  if (trials > 100000) return "trials must be <= 100000";
  return std::nullopt;
}

namespace {

/// One trial, filling rows[0, steps * q). Each trial seeds its own engine
/// from (seed, trial) so trials are independent of how many run before them.
void run_trial(const scenario::Scenario& sc, const SimOptions& opt, int trial,
               StepRow* rows) {
  using core::Pose;
  using core::State;
  using core::Velocity;
  std::seed_seq seq{static_cast<std::uint32_t>(opt.seed), static_cast<std::uint32_t>(opt.seed >> 32),
                    static_cast<std::uint32_t>(trial)};
  std::mt19937_64 rng(seq);
  // Boost's ziggurat normal: several times cheaper than std's polar method.
  boost::random::normal_distribution<double> normal(0.0, 1.0);
  const double noise_on = opt.measurement_noise ? 1.0 : 0.0;
  const double psi_std = noise_on * std::sqrt(sc.psi_noise_var);
  // beta = -xi + eta + pi: xi and eta carry half of beta's variance each.
  const double half_beta_std = noise_on * std::sqrt(sc.beta_noise_var / 2.0);

  const std::size_t q = sc.follower_count();
  const core::EkfParams params = sc.ekf_params();
  const core::FormationController ctrl(sc.controller_config());
  const Eigen::Matrix3d p0 = sc.p0();
  const double d = sc.d, tc = sc.tc;

  Pose leader = sc.leader_initial_pose;
  std::vector<Pose> fp(q);
  std::vector<core::FollowerEkf> ekf(q);
  for (std::size_t i = 0; i < q; ++i) {
    fp[i] = sc.follower_initial_pose(i);
    ekf[i] = core::FollowerEkf(params, sc.followers[i].initial_estimate, p0);
  }
  const core::Setpoint zero_rate = core::Setpoint::Zero();
  const std::size_t steps = sc.steps();
  for (std::size_t k = 0; k < steps; ++k) {
    const Velocity ul = sc.leader_input(k);
    for (std::size_t i = 0; i < q; ++i) {
      const State truth = core::relative_state(leader, fp[i], d);
      // Leader camera: psi (marker P) and xi (follower centre C); follower camera: eta.
      const double psi_m = truth(1) + psi_std * normal(rng);
      const double xi_m =
          core::view_angle(leader, {fp[i].x, fp[i].y}) + half_beta_std * normal(rng);
      const double eta_m =
          core::view_angle(fp[i], {leader.x, leader.y}) + half_beta_std * normal(rng);
      const core::Output y(core::wrap_angle(psi_m),
                           core::wrap_angle(-xi_m + eta_m + core::kPi));  // Eq. (3)
      ekf[i].update(y);
      const State& est = ekf[i].state();
      const core::Setpoint& des = sc.followers[i].desired;
      const State& law_state = opt.control_on_truth ? truth : est;
      const core::InputMatrix g_est = core::input_matrix(est, d);
      const Velocity uf = opt.control_on_truth
                              ? ctrl.command(law_state, des, zero_rate, ul)
                              : ctrl.command(law_state, g_est, des, zero_rate, ul);
      StepRow& r = rows[k * q + i];
      r.trial = trial;
      r.step = k;
      r.t = static_cast<double>(k) * tc;
      r.follower = static_cast<int>(i) + 1;
      r.leader = leader;
      r.follower_pose = fp[i];
      r.truth = truth;
      r.estimate = est;
      r.nees = core::nees(core::estimation_error(truth, est), ekf[i].covariance());
      r.omega_l = ul(1);
      r.desired = des;
      fp[i] = core::unicycle_step(fp[i], uf, tc);
      r.det_j = core::det_jbar_from_rate(r.estimate, ekf[i].predict(g_est, uf, ul).rate, ul);
    }
    leader = core::unicycle_step(leader, ul, tc);
  }
}

}  // namespace

SimResult simulate(const scenario::Scenario& sc, const SimOptions& opt) {
  SimResult out;
  const std::size_t q = sc.follower_count();
  const std::size_t per_trial = sc.steps() * q;
  // Sized (and its pages touched) before the clock starts: the loop only fills it.
  out.rows.resize(static_cast<std::size_t>(opt.trials) * per_trial);
  const auto t0 = std::chrono::steady_clock::now();
  for (int trial = 0; trial < opt.trials; ++trial)
    run_trial(sc, opt, trial, out.rows.data() + static_cast<std::size_t>(trial) * per_trial);
  const auto t1 = std::chrono::steady_clock::now();
  out.summary = summarize(out.rows, opt.trials, q);
  out.summary.wall_seconds = std::chrono::duration<double>(t1 - t0).count();
  return out;
}

}  // namespace formation::sim
