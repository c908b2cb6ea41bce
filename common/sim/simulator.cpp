#include "formation/sim/simulator.h"

#include <boost/random/normal_distribution.hpp>
#include <chrono>
#include <map>
#include <random>
#include <stdexcept>

#include "formation/core/angles.h"
#include "formation/core/controller.h"
#include "formation/core/delayed_fusion.h"
#include "formation/core/ekf.h"
#include "formation/core/observability.h"
#include "formation/core/watchdog.h"

namespace formation::sim {

std::optional<std::string> SimOptions::validate() const {
  if (trials < 1) return "trials must be >= 1";
  if (trials > 100000) return "trials must be <= 100000";
  if (history_steps < 1) return "history_steps must be >= 1";
  for (const auto& f : faults)
    if (auto e = f.validate()) return "fault " + f.to_string() + ": " + *e;
  for (const auto& f : faults)
    if (f.link != "obs" && f.link != "xi" && f.link != "eta" && f.link != "cmd")
      return "formation sim models the links obs, xi, eta and cmd (got " + f.link + ")";
  return std::nullopt;
}

namespace {

/// One link instance (a fault applied to one robot's stream), or a perfect link.
struct Link {
  std::optional<netem::LinkModel> model;
  /// Sends a sample at t: a perfect link hands it over at once
  /// (handle(sample, t)), a faulty one puts it in flight on `line` (or loses it).
  template <class T, class F>
  void send(double t, const T& sample, netem::DelayLine<T>& line, F&& handle) {
    if (!model) {
      handle(sample, t);
    } else if (const auto at = model->deliver_time(t)) {
      line.push(*at, sample);
    }
  }
  /// The delay the delay-aware estimator assumes for this link [s].
  double nominal_delay() const {
    if (!model) return 0.0;
    const auto& f = model->fault();
    return f.delay + (f.dist == netem::Jitter::kExponential ? f.jitter : 0.0);
  }
};

Link make_link(const std::vector<netem::LinkFault>& faults, const char* name, std::uint32_t robot,
               std::uint64_t seed) {
  Link l;
  if (const auto* f = netem::find_fault(faults, name, robot)) l.model.emplace(*f, seed);
  return l;
}

/// The leader camera's frame k: psi_i and xi_i of every follower.
struct LeaderFrame {
  std::size_t step;
  std::vector<double> psi, xi;
};
struct EtaSample {
  std::size_t step;
  double eta;
};
struct CommandSample {
  std::size_t step;
  core::Velocity u;
};

/// What the leader's filter of one follower has received and not yet fused.
struct Inbox {
  // Naive: the newest arrivals and whether they came since the last fusion.
  std::optional<std::pair<double, double>> leader;  ///< (psi, xi)
  std::optional<double> eta;
  bool new_leader = false, new_eta = false;
  // Delay-aware: parts of each step's measurement, by step.
  std::map<std::size_t, std::pair<std::optional<std::pair<double, double>>, std::optional<double>>> parts;
};

/// One trial, filling rows[0, steps * q). Each trial seeds its own engines
/// from (seed, trial) so trials are independent of how many run before them.
void run_trial(const scenario::Scenario& sc, const SimOptions& opt, int trial, StepRow* rows, LinkCounts& counts) {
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
  const bool aware = opt.estimator == EstimatorKind::kDelayAware;

  // Links have engines of their own: the measurement noise is the same with and without faults.
  const std::uint64_t link_seed = opt.seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(trial) * 1000003ULL;
  Link leader_link = make_link(opt.faults, "obs", 0, link_seed);
  std::vector<Link> eta_link, cmd_link;
  for (std::size_t i = 0; i <= q; ++i) {
    eta_link.push_back(make_link(opt.faults, "obs", static_cast<std::uint32_t>(i), link_seed + 2 * i + 1));
    cmd_link.push_back(make_link(opt.faults, "cmd", static_cast<std::uint32_t>(i), link_seed + 2 * i + 2));
  }
  netem::DelayLine<LeaderFrame> leader_line;
  std::vector<netem::DelayLine<EtaSample>> eta_line(q + 1);
  std::vector<netem::DelayLine<CommandSample>> cmd_line(q + 1);
  // Per robot (0 = leader): the command in force, the step it was issued at,
  // the executor's watchdog over the arrivals, and what the robot moves with.
  std::vector<Velocity> in_force(q + 1, Velocity::Zero());
  std::vector<long> in_force_step(q + 1, -1);
  std::vector<core::CommandWatchdog> watchdog(q + 1, core::CommandWatchdog(sc.command_timeout));
  std::vector<Velocity> applied(q + 1, Velocity::Zero());
  // Per robot: the inputs as the delay-aware filter expects them applied.
  std::vector<core::InputDelay> expected;
  for (std::size_t i = 0; i <= q; ++i)
    expected.emplace_back(aware ? core::action_lag(cmd_link[i].nominal_delay(), tc) : 0);

  Pose leader = sc.leader_initial_pose;
  std::vector<Pose> fp(q);
  std::vector<core::FollowerEkf> ekf(q);
  std::vector<core::DelayAwareEkf> dekf;
  std::vector<Inbox> inbox(q);
  for (std::size_t i = 0; i < q; ++i) {
    fp[i] = sc.follower_initial_pose(i);
    ekf[i] = core::FollowerEkf(params, sc.followers[i].initial_estimate, p0);
    if (aware) dekf.emplace_back(ekf[i], opt.history_steps);
  }
  auto state_of = [&](std::size_t i) -> const State& { return aware ? dekf[i].state() : ekf[i].state(); };
  auto cov_of = [&](std::size_t i) -> const Eigen::Matrix3d& {
    return aware ? dekf[i].covariance() : ekf[i].covariance();
  };
  const core::Setpoint zero_rate = core::Setpoint::Zero();
  const std::size_t steps = sc.steps();
  LeaderFrame frame;
  frame.psi.resize(q);
  frame.xi.resize(q);
  std::vector<State> truth(q);
  std::vector<Velocity> issued(q);             // this step's command to each follower
  std::vector<core::InputMatrix> g_est(q);     // at this step's estimate
  for (std::size_t k = 0; k < steps; ++k) {
    const double t = static_cast<double>(k) * tc, due = t + 0.5 * tc;
    const Velocity ul = sc.leader_input(k);
    // Cameras at t: the leader's psi_i (marker P) and xi_i (centre C), follower i's eta.
    frame.step = k;
    for (std::size_t i = 0; i < q; ++i) {
      truth[i] = core::relative_state(leader, fp[i], d);
      frame.psi[i] = truth[i](1) + psi_std * normal(rng);
      frame.xi[i] = core::view_angle(leader, {fp[i].x, fp[i].y}) + half_beta_std * normal(rng);
      const double eta = core::view_angle(fp[i], {leader.x, leader.y}) + half_beta_std * normal(rng);
      auto on_eta = [&in = inbox[i], aware](const EtaSample& e, double) {
        in.eta = e.eta;
        in.new_eta = true;
        if (aware) in.parts[e.step].second = e.eta;
      };
      eta_link[i + 1].send(t, EtaSample{k, eta}, eta_line[i + 1], on_eta);
      eta_line[i + 1].pop_due(due, on_eta);  // what has reached the leader by this cycle
    }
    auto on_frame = [&](const LeaderFrame& f, double) {
      for (std::size_t i = 0; i < q; ++i) {
        const std::pair<double, double> pe{f.psi[i], f.xi[i]};
        inbox[i].leader = pe;
        inbox[i].new_leader = true;
        if (aware) inbox[i].parts[f.step].first = pe;
      }
    };
    leader_link.send(t, frame, leader_line, on_frame);
    leader_line.pop_due(due, on_frame);
    for (std::size_t i = 0; i < q; ++i) {
      Inbox& in = inbox[i];
      auto y_of = [](const std::pair<double, double>& pe, double eta) {
        return core::output_from_view_angles(pe.first, pe.second, eta);
      };
      if (!aware) {
        if (in.new_leader && in.new_eta) ekf[i].update(y_of(*in.leader, *in.eta));
        in.new_leader = in.new_eta = false;
      } else {
        for (auto it = in.parts.begin(); it != in.parts.end();) {
          if (it->second.first && it->second.second) {
            const auto r = dekf[i].fuse(it->first, y_of(*it->second.first, *it->second.second));
            counts.too_old += r == core::DelayAwareEkf::Fusion::kTooOld;
            it = in.parts.erase(it);
          } else if (it->first + opt.history_steps < k) {
            ++counts.too_old;  // its other half never came in time
            it = in.parts.erase(it);
          } else {
            ++it;
          }
        }
      }
    }
    // Commands: the law on the estimate (delay-aware: on the state predicted for when it acts).
    // Each robot applies the newest command that has reached it (zero-order
    // hold); older ones are refused as stale, as the executor does.
    auto on_command = [&](std::size_t r) {
      return [&, r](const CommandSample& c, double at) {
        if (static_cast<long>(c.step) > in_force_step[r]) {
          in_force[r] = c.u;
          in_force_step[r] = static_cast<long>(c.step);
          watchdog[r].arrived(at);
        }
      };
    };
    if (aware) expected[0].issue(ul);
    cmd_link[0].send(t, CommandSample{k, ul}, cmd_line[0], on_command(0));
    for (std::size_t i = 0; i < q; ++i) {
      const State& est = state_of(i);
      const core::Setpoint& des = sc.followers[i].desired;
      g_est[i] = core::input_matrix(est, d);
      Velocity& uf = issued[i];
      if (opt.control_on_truth) {
        uf = ctrl.command(truth[i], des, zero_rate, ul);
      } else if (aware && expected[i + 1].lag() > 0) {
        const State s = core::forecast(est, k, expected[i + 1], expected[0], d, tc);
        uf = ctrl.command(s, core::input_matrix(s, d), des, zero_rate, ul);
      } else {
        uf = ctrl.command(est, g_est[i], des, zero_rate, ul);
      }
      if (aware) expected[i + 1].issue(uf);
      cmd_link[i + 1].send(t, CommandSample{k, uf}, cmd_line[i + 1], on_command(i + 1));
      StepRow& r = rows[k * q + i];
      r.trial = trial;
      r.step = k;
      r.t = t;
      r.follower = static_cast<int>(i) + 1;
      r.leader = leader;
      r.follower_pose = fp[i];
      r.truth = truth[i];
      r.estimate = est;
      r.nees = core::nees(core::estimation_error(truth[i], est), cov_of(i));
      r.omega_l = ul(1);
      r.desired = des;
    }
    for (std::size_t r = 0; r <= q; ++r) {
      cmd_line[r].pop_due(due, on_command(r));
      applied[r] = watchdog[r].guard(in_force[r], t + tc);  // checked where the executor checks it
    }
    // The filter's time update over [k, k + 1): with the inputs the robots apply
    // over it (the distributed estimator has them from the poses at k + 1,
    // before its next update), or the commands as issued (naive) or as expected
    // applied (delay-aware).
    for (std::size_t i = 0; i < q; ++i) {
      const Velocity pf = opt.applied_inputs ? applied[i + 1] : aware ? expected[i + 1].applied(k) : issued[i];
      const Velocity pl = opt.applied_inputs ? applied[0] : aware ? expected[0].applied(k) : ul;
      const core::Linearization lin = aware ? dekf[i].predict(g_est[i], pf, pl) : ekf[i].predict(g_est[i], pf, pl);
      StepRow& r = rows[k * q + i];
      r.det_j = core::det_jbar_from_rate(r.estimate, lin.rate, pl);
    }
    for (std::size_t i = 0; i < q; ++i) fp[i] = core::unicycle_step(fp[i], applied[i + 1], tc);
    leader = core::unicycle_step(leader, applied[0], tc);
  }
  for (const Link* l : {&leader_link}) {
    if (l->model) {
      counts.sent += l->model->sent();
      counts.dropped += l->model->dropped();
    }
  }
  for (std::size_t i = 0; i <= q; ++i)
    for (const Link* l : {&eta_link[i], &cmd_link[i]})
      if (l->model) {
        counts.sent += l->model->sent();
        counts.dropped += l->model->dropped();
      }
  if (aware)
    for (const auto& f : dekf) counts.late_fused += f.stats().late;
  for (const auto& w : watchdog) counts.watchdog_stops += w.stops();
}

}  // namespace

SimResult simulate(const scenario::Scenario& sc, const SimOptions& opt) {
  SimResult out;
  const std::size_t q = sc.follower_count();
  const std::size_t per_trial = sc.steps() * q;
  const double rows = static_cast<double>(per_trial) * opt.trials;
  if (rows > static_cast<double>(kMaxRows))
    throw std::length_error(sc.source + ": " + std::to_string(sc.steps()) + " steps x " + std::to_string(q) +
                            " followers x " + std::to_string(opt.trials) + " trials is " +
                            std::to_string(static_cast<long long>(rows)) + " rows to hold, more than " +
                            std::to_string(kMaxRows) + ": shorten duration, or run fewer trials or followers");
  // Sized (and its pages touched) before the clock starts: the loop only fills it.
  out.rows.resize(static_cast<std::size_t>(opt.trials) * per_trial);
  const auto t0 = std::chrono::steady_clock::now();
  for (int trial = 0; trial < opt.trials; ++trial)
    run_trial(sc, opt, trial, out.rows.data() + static_cast<std::size_t>(trial) * per_trial, out.links);
  const auto t1 = std::chrono::steady_clock::now();
  out.summary = summarize(out.rows, opt.trials, q);
  out.summary.wall_seconds = std::chrono::duration<double>(t1 - t0).count();
  return out;
}

}  // namespace formation::sim
