#include "formation/loop/leader_loop.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "formation/core/nees.h"
#include "formation/core/observability.h"

namespace formation::loop {

const char* to_string(Architecture a) { return a == Architecture::kDecentralized ? "decentralized" : "centralized"; }

std::optional<Architecture> parse_architecture(const std::string& s) {
  if (s == "centralized") return Architecture::kCentralized;
  if (s == "decentralized") return Architecture::kDecentralized;
  return std::nullopt;
}

const char* to_string(Silence s) {
  switch (s) {
    case Silence::kNone: return "heard";
    case Silence::kExecutor: return "executor silent";
    case Silence::kLeaderExecutor: return "leader executor silent";
    case Silence::kCamera: return "camera silent";
    case Silence::kLeaderInput: return "leader input silent";
    case Silence::kLeaderCamera: return "leader camera silent";
  }
  return "?";
}

const char* to_string(LoopEvent::Kind kind) {
  switch (kind) {
    case LoopEvent::Kind::kLost: return "lost";
    case LoopEvent::Kind::kBack: return "back";
    case LoopEvent::Kind::kSettled: return "settled";
    case LoopEvent::Kind::kSettleTimedOut: return "settle_timed_out";
    case LoopEvent::Kind::kCovarianceReset: return "covariance_reset";
    case LoopEvent::Kind::kLeaderResumes: return "leader_resumes";
    case LoopEvent::Kind::kHeld: return "held";
    case LoopEvent::Kind::kResumed: return "resumed";
  }
  return "?";
}

std::size_t filter_history(bool delay_aware, std::size_t history, double lost_timeout, double tc) {
  const auto rewind = static_cast<std::size_t>(std::ceil(2.0 * lost_timeout / tc)) + 2;
  return delay_aware ? std::max(history, rewind) : rewind;
}

std::vector<std::size_t> command_lags(Architecture arch, const std::vector<netem::LinkFault>& faults,
                                      std::size_t followers, double tc, bool delay_aware) {
  std::vector<std::size_t> lags;
  const bool lagged = delay_aware && arch == Architecture::kCentralized;
  for (std::uint32_t j = 0; j <= followers; ++j)
    lags.push_back(lagged ? core::action_lag(netem::nominal_delay(netem::find_fault(faults, "cmd", j)), tc) : 0);
  return lags;
}

std::optional<std::string> LoopConfig::validate() const {
  if (auto e = controller.validate()) return e;
  if (!(ekf.tc > 0.0)) return "tc must be > 0";
  if (history < 1) return "history must be >= 1 step";
  if (!(settle_range_sd > 0.0 && settle_range_sd <= 1.0)) return "settle_range_sd must be in (0, 1]";
  if (!(settle_max >= 0.0 && settle_max <= 60.0)) return "settle_max must be in [0, 60] s";
  if (!(observable_threshold >= 0.0)) return "observable_threshold must be >= 0";
  return active_sensing.validate(ekf.tc);
}

LeaderLoop::LeaderLoop(const LoopConfig& config, const std::vector<core::State>& initial,
                       const std::vector<std::size_t>& lags)
    : cfg_(config), ctrl_(config.controller), leader_expected_(lags.empty() ? 0 : lags[0]) {
  assert(!cfg_.validate());
  assert(lags.size() == initial.size() + 1);
  for (std::size_t i = 0; i < initial.size(); ++i)
    trackers_.push_back(Tracker{core::DelayAwareEkf(core::FollowerEkf(cfg_.ekf, initial[i], cfg_.p0), cfg_.history),
                                core::FollowerStanding(static_cast<std::size_t>(std::ceil(cfg_.settle_max / cfg_.ekf.tc)),
                                                      cfg_.settle_range_sd),
                                core::InputDelay(lags[i + 1])});
  if (cfg_.active_sensing.enabled())
    active_.emplace(cfg_.active_sensing, cfg_.ekf.tc, cfg_.controller, cfg_.leader_start);
}

void LeaderLoop::join(std::size_t first, const std::vector<core::Setpoint>& desired) {
  assert(desired.size() == trackers_.size());
  for (std::size_t i = 0; i < trackers_.size(); ++i) {
    // The robots were stopped in formation by their watchdogs: the range from the setpoint.
    trackers_[i].filter.reset(core::State(desired[i](0), desired[i](1), 0.0), cfg_.p0, first);
    trackers_[i].standing.set_lost();
    for (std::size_t m = 0; m < first; ++m) trackers_[i].expected.issue(core::Velocity::Zero());
  }
  for (std::size_t m = 0; m < first; ++m) leader_expected_.issue(core::Velocity::Zero());
  hold_leader_ = true;
}

core::Velocity LeaderLoop::leader_command(std::size_t k, const core::Velocity& planned,
                                          std::vector<LoopEvent>& events) {
  if (hold_leader_ && std::none_of(trackers_.begin(), trackers_.end(), [](const Tracker& t) { return t.standing.lost(); })) {
    hold_leader_ = false;
    LoopEvent e;
    e.kind = LoopEvent::Kind::kLeaderResumes;
    e.step = k;
    events.push_back(e);
  }
  core::Velocity ul = hold_leader_ ? core::Velocity::Zero() : planned;
  if (active_ && hold_leader_) {
    active_->hold();
  } else if (active_) {
    std::vector<FollowerOutlook> outlooks;
    for (std::size_t i = 0; i < trackers_.size(); ++i) outlooks.push_back(outlook(i));
    ul = active_->command(planned, outlooks);
  }
  leader_expected_.issue(ul);
  return ul;
}

LeaderStepInfo leader_step_info(const ActiveSensing* a, const core::Velocity& ul) {
  LeaderStepInfo s;
  s.commanded = ul;
  s.planned_omega = ul(1);
  if (a) {
    const ActiveSensingStep& last = a->last();
    s.active = true;
    s.excitation_on = last.on;
    s.planned_omega = last.planned(1);
    s.planned_pose = last.planned_pose;
    s.cross_track = last.cross_track;
  }
  return s;
}

RemoteOutlook::RemoteOutlook(const core::EkfParams& params, std::size_t followers, double lost_timeout)
    : followers_(followers, Heard{core::FollowerEkf(params, core::State(1.0, 0.0, 0.0), Eigen::Matrix3d::Identity()),
                                  core::Setpoint(1.0, 0.0), false, std::nullopt}),
      stale_(static_cast<std::size_t>(std::ceil(lost_timeout / params.tc))) {}

void RemoteOutlook::heard(std::size_t i, std::size_t step, const core::State& s, const Eigen::Matrix3d& p,
                          const core::Setpoint& desired, bool driven) {
  assert(i < followers_.size());
  Heard& h = followers_[i];
  if (h.step && step < *h.step) return;
  h.filter = core::FollowerEkf(h.filter.params(), s, p);
  h.desired = desired;
  h.driven = driven;
  h.step = step;
}

std::vector<FollowerOutlook> RemoteOutlook::at(std::size_t k) const {
  std::vector<FollowerOutlook> out;
  for (const Heard& h : followers_) out.push_back({&h.filter, h.desired, h.driven && h.step && *h.step + stale_ >= k});
  return out;
}

FollowerOutlook LeaderLoop::outlook(std::size_t i) const {
  const Tracker& t = trackers_[i];
  return {&t.filter.filter(), t.desired, t.standing.driven()};
}

void LeaderLoop::step(std::size_t k, const core::Velocity& ul, const LeaderMotion& leader,
                      const std::vector<FollowerInputs>& in, std::vector<FollowerStep>& out,
                      std::vector<LoopEvent>& events) {
  assert(in.size() == trackers_.size());
  out.resize(trackers_.size());
  for (std::size_t i = 0; i < trackers_.size(); ++i) step_one(i, k, ul, leader, in[i], out[i], events);
  leader_stood_ = leader.stood_from.has_value();
}

void LeaderLoop::step_one(std::size_t i, std::size_t k, const core::Velocity& ul, const LeaderMotion& leader,
                          const FollowerInputs& in, FollowerStep& out, std::vector<LoopEvent>& events) {
  Cycle c{i, k, ul, leader, in, out, events, trackers_[i]};
  revise(c);
  stand(c);
  fuse(c);
  command(c);
  predict(c);
  monitor(c);
}

LoopEvent LeaderLoop::event(const Cycle& c, LoopEvent::Kind kind) const {
  LoopEvent e;
  e.kind = kind;
  e.follower = c.i + 1;
  e.step = c.k;
  e.range = c.t.filter.state()(0);
  e.range_sd = std::sqrt(c.t.filter.covariance()(0, 0));
  if (c.in.truth) e.true_range = (*c.in.truth)(0);
  return e;
}

void LeaderLoop::revise(Cycle& c) {
  Tracker& t = c.t;
  t.desired = c.in.desired;
  // What the robots moved with over the steps since the last cycle, in place
  // of what was assumed: the predictions (15) since redone on those inputs.
  core::revise_applied(t.filter, c.in.moved, c.leader.moved);
  // Since the leader's last pose the filter has predicted it moving on u_L,
  // while its executor was dead and the robot standing: those steps redone
  // standing, or a long outage leaves the range off by v_L x the outage.
  if (c.leader.stood_from && !leader_stood_)
    c.leader_whole = t.filter.revise_leader_input(*c.leader.stood_from, core::Velocity::Zero());
}

void LeaderLoop::stand(Cycle& c) {
  using Kind = LoopEvent::Kind;
  Tracker& t = c.t;
  const FollowerInputs& in = c.in;
  std::optional<core::Output> fresh = in.measured.newest;
  if (!in.measured.by_step.empty()) fresh = in.measured.by_step.back().second;
  const auto change = t.standing.on_cycle(c.k, in.silence != Silence::kNone, fresh.has_value());
  if (change == core::FollowerStanding::Change::kLost) {
    LoopEvent e = event(c, Kind::kLost);
    e.why = in.silence;
    if (in.silence == Silence::kExecutor) {
      // Since its last pose the filter has predicted it moving on the commands
      // sent, while its executor was dead and the robot standing (stopped by
      // its watchdog, within command_timeout): redo those steps stopped, or the
      // range it is re-initialised with when back is off by v x lost_timeout.
      e.repredicted_from = in.last_pose_step + 1;
      e.whole = t.filter.revise_follower_input(*e.repredicted_from, core::Velocity::Zero());
    } else if (in.silence == Silence::kLeaderExecutor) {
      e.repredicted_from = c.leader.stood_from;
      e.whole = c.leader_whole;
    }
    c.events.push_back(e);
  } else if (change == core::FollowerStanding::Change::kBack) {
    // Re-initialised from its first fresh measurement, the range kept: a
    // single frame does not observe it.
    const double range = t.filter.state()(0);
    t.filter.reset(core::State(range, (*fresh)(0), (*fresh)(1)), cfg_.p0, c.k);
    c.reinitialised = c.measured = true;
    c.events.push_back(event(c, Kind::kBack));
  }
  // A hold is reported when it starts and ends; a lost follower is stopped anyway (and reported back instead).
  c.held = t.standing.lost() ? Silence::kNone : in.held;
  if (c.held != t.held && !t.standing.lost()) {
    LoopEvent e = event(c, c.held != Silence::kNone ? Kind::kHeld : Kind::kResumed);
    e.why = c.held != Silence::kNone ? c.held : t.held;
    c.events.push_back(e);
  }
  t.held = c.held;
}

void LeaderLoop::fuse(Cycle& c) {
  Tracker& t = c.t;
  const MeasurementPairing::Taken& m = c.in.measured;
  if (t.standing.lost() || c.reinitialised) {
    // Nothing (more) to fuse; a lost robot is told to stop (command).
  } else if (cfg_.delay_aware) {
    // The update (16) at the step each measurement is of, the steps since redone.
    for (const auto& [step, y] : m.by_step) {
      const auto r = t.filter.fuse(step, y);
      c.measured |= r == core::DelayAwareEkf::Fusion::kFused;
      too_old_ += r == core::DelayAwareEkf::Fusion::kTooOld;
    }
  } else if (m.newest) {
    // The update (16), fused as current whenever it was taken (the paper's rule).
    c.measured = t.filter.fuse(t.filter.step(), *m.newest) == core::DelayAwareEkf::Fusion::kFused;
  }
}

void LeaderLoop::command(Cycle& c) {
  using Kind = LoopEvent::Kind;
  Tracker& t = c.t;
  const double d = cfg_.ekf.d, tc = cfg_.ekf.tc;
  c.est = t.filter.state();
  c.p = t.filter.covariance();
  c.g = core::input_matrix(c.est, d);
  if (const auto settle = t.standing.on_filtered(c.k, t.filter.filter());
      settle != core::FollowerStanding::Change::kNone)
    c.events.push_back(event(c, settle == core::FollowerStanding::Change::kSettled ? Kind::kSettled : Kind::kSettleTimedOut));
  // The input-state feedback linearizing law (19)-(20) on the estimate.
  const core::Setpoint zero_rate = core::Setpoint::Zero();
  core::Velocity uf;
  if (!t.standing.driven() || c.held != Silence::kNone) {
    uf = core::Velocity::Zero();
  } else if (cfg_.control_on_truth && c.in.truth) {
    uf = ctrl_.command(*c.in.truth, c.in.desired, zero_rate, c.ul);
  } else if (t.expected.lag() > 0) {
    // The command acts lag steps from now: the law on the state forecast for then.
    const core::State s = core::forecast(c.est, c.k, t.expected, leader_expected_, d, tc, cfg_.ekf.discretization);
    uf = ctrl_.command(s, core::input_matrix(s, d), c.in.desired, zero_rate, c.ul);
  } else {
    uf = ctrl_.command(c.est, c.g, c.in.desired, zero_rate, c.ul);
  }
  t.expected.issue(uf);
  c.out.command = uf;
  c.out.estimate = c.est;
  c.out.covariance = c.p;
}

void LeaderLoop::predict(Cycle& c) {
  Tracker& t = c.t;
  const core::Velocity& uf = c.out.command;
  // The prediction (15) to k + 1 under the inputs expected over this period
  // gives psi_dot for det Jbar (13)-(14).
  const core::Velocity pf = t.expected.applied(c.k),
                       pl = c.leader.stood_from ? core::Velocity::Zero() : leader_expected_.applied(c.k);
  const core::Linearization lin = t.filter.predict(c.g, pf, pl);
  c.out.det_j = core::det_jbar_from_rate(c.est, lin.rate, pl);
  // The EOJ at the command just computed: from the prediction's linearisation when that is at the same inputs.
  if (cfg_.sigma_min)
    c.out.sigma_min = core::smallest_singular_value(pf == uf && pl == c.ul
                                                        ? core::extended_output_jacobian(c.est, c.g, lin, uf, c.ul, cfg_.ekf.d)
                                                        : core::extended_output_jacobian(c.est, uf, c.ul, cfg_.ekf.d));
}

void LeaderLoop::monitor(Cycle& c) {
  Tracker& t = c.t;
  // The covariance must stay symmetric positive definite; if numerics broke
  // it, start again from the current state with P0 (reported).
  if (!t.filter.filter().covariance_ok()) {
    t.filter.reset(t.filter.state(), cfg_.p0, c.k + 1);
    c.events.push_back(event(c, LoopEvent::Kind::kCovarianceReset));
  }
  FollowerStep& out = c.out;
  out.lost = t.standing.lost();
  out.held = c.held != Silence::kNone;
  out.driven = t.standing.driven();
  out.observable = std::abs(out.det_j) > cfg_.observable_threshold;
  out.measured = c.measured;
  out.nees = c.in.truth ? std::optional<double>(core::nees(core::estimation_error(*c.in.truth, c.est), c.p))
                        : std::nullopt;
}

core::Velocity leader_input(std::size_t k, const core::Velocity& planned, LeaderLoop* centralized, ActiveSensing* host,
                            const RemoteOutlook* remote, std::vector<LoopEvent>& events) {
  if (centralized) return centralized->leader_command(k, planned, events);
  if (host) {
    assert(remote);
    return host->command(planned, remote->at(k));
  }
  return planned;
}

}  // namespace formation::loop
