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

std::vector<std::size_t> command_lags(const std::vector<netem::LinkFault>& faults, std::size_t followers, double tc,
                                      bool delay_aware) {
  std::vector<std::size_t> lags;
  for (std::uint32_t j = 0; j <= followers; ++j)
    lags.push_back(delay_aware ? core::action_lag(netem::nominal_delay(netem::find_fault(faults, "cmd", j)), tc) : 0);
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
  using Kind = LoopEvent::Kind;
  Tracker& t = trackers_[i];
  const double d = cfg_.ekf.d, tc = cfg_.ekf.tc;
  auto event = [&](Kind kind) {
    LoopEvent e;
    e.kind = kind;
    e.follower = i + 1;
    e.step = k;
    e.range = t.filter.state()(0);
    e.range_sd = std::sqrt(t.filter.covariance()(0, 0));
    if (in.truth) e.true_range = (*in.truth)(0);
    return e;
  };
  t.desired = in.desired;
  // What the robots moved with over the steps since the last cycle, in place of what was assumed.
  core::revise_applied(t.filter, in.moved, leader.moved);
  // Since the leader's last pose the filter has predicted it moving on u_L,
  // while its executor was dead and the robot standing: those steps redone
  // standing, or a long outage leaves the range off by v_L x the outage.
  bool leader_whole = true;
  if (leader.stood_from && !leader_stood_) {
    leader_whole = t.filter.revise_leader_input(*leader.stood_from, core::Velocity::Zero());
  }
  std::optional<core::Output> fresh = in.measured.newest;
  if (!in.measured.by_step.empty()) fresh = in.measured.by_step.back().second;
  bool measured = false, reinitialised = false;
  const auto change = t.standing.on_cycle(k, in.silence != Silence::kNone, fresh.has_value());
  if (change == core::FollowerStanding::Change::kLost) {
    LoopEvent e = event(Kind::kLost);
    e.why = in.silence;
    if (in.silence == Silence::kExecutor) {
      // Since its last pose the filter has predicted it moving on the commands
      // sent, while its executor was dead and the robot standing (stopped by
      // its watchdog, within command_timeout): redo those steps stopped, or the
      // range it is re-initialised with when back is off by v x lost_timeout.
      e.repredicted_from = in.last_pose_step + 1;
      e.whole = t.filter.revise_follower_input(*e.repredicted_from, core::Velocity::Zero());
    } else if (in.silence == Silence::kLeaderExecutor) {
      e.repredicted_from = leader.stood_from;
      e.whole = leader_whole;
    }
    events.push_back(e);
  } else if (change == core::FollowerStanding::Change::kBack) {
    // Re-initialised from its first fresh measurement, the range kept: a
    // single frame does not observe it.
    const double range = t.filter.state()(0);
    t.filter.reset(core::State(range, (*fresh)(0), (*fresh)(1)), cfg_.p0, k);
    reinitialised = measured = true;
    events.push_back(event(Kind::kBack));
  }
  // A hold is reported when it starts and ends; a lost follower is stopped anyway (and reported back instead).
  const Silence held = t.standing.lost() ? Silence::kNone : in.held;
  if (held != t.held && !t.standing.lost()) {
    LoopEvent e = event(held != Silence::kNone ? Kind::kHeld : Kind::kResumed);
    e.why = held != Silence::kNone ? held : t.held;
    events.push_back(e);
  }
  t.held = held;
  if (t.standing.lost() || reinitialised) {
    // Nothing (more) to fuse; a lost robot is told to stop (below).
  } else if (cfg_.delay_aware) {
    for (const auto& [step, y] : in.measured.by_step) {
      const auto r = t.filter.fuse(step, y);
      measured |= r == core::DelayAwareEkf::Fusion::kFused;
      too_old_ += r == core::DelayAwareEkf::Fusion::kTooOld;
    }
  } else if (in.measured.newest) {
    // Fused as current whenever it was taken (the paper's rule).
    measured = t.filter.fuse(t.filter.step(), *in.measured.newest) == core::DelayAwareEkf::Fusion::kFused;
  }
  const core::State est = t.filter.state();
  const Eigen::Matrix3d p = t.filter.covariance();
  const core::InputMatrix g = core::input_matrix(est, d);
  if (const auto settle = t.standing.on_filtered(k, t.filter.filter());
      settle != core::FollowerStanding::Change::kNone)
    events.push_back(event(settle == core::FollowerStanding::Change::kSettled ? Kind::kSettled : Kind::kSettleTimedOut));
  const core::Setpoint zero_rate = core::Setpoint::Zero();
  core::Velocity uf;
  if (!t.standing.driven() || held != Silence::kNone) {
    uf = core::Velocity::Zero();
  } else if (cfg_.control_on_truth && in.truth) {
    uf = ctrl_.command(*in.truth, in.desired, zero_rate, ul);
  } else if (t.expected.lag() > 0) {
    // The command acts lag steps from now: the law on the state forecast for then.
    const core::State s = core::forecast(est, k, t.expected, leader_expected_, d, tc, cfg_.ekf.discretization);
    uf = ctrl_.command(s, core::input_matrix(s, d), in.desired, zero_rate, ul);
  } else {
    uf = ctrl_.command(est, g, in.desired, zero_rate, ul);
  }
  t.expected.issue(uf);
  out.command = uf;
  out.estimate = est;
  out.covariance = p;
  // The prediction to k + 1 under the inputs expected over this period gives psi_dot for det Jbar.
  const core::Velocity pf = t.expected.applied(k),
                       pl = leader.stood_from ? core::Velocity::Zero() : leader_expected_.applied(k);
  const core::Linearization lin = t.filter.predict(g, pf, pl);
  out.det_j = core::det_jbar_from_rate(est, lin.rate, pl);
  // The EOJ at the command just computed: from the prediction's linearisation when that is at the same inputs.
  if (cfg_.sigma_min)
    out.sigma_min = core::smallest_singular_value(pf == uf && pl == ul
                                                      ? core::extended_output_jacobian(est, g, lin, uf, ul, d)
                                                      : core::extended_output_jacobian(est, uf, ul, d));
  // The covariance must stay symmetric positive definite; if numerics broke
  // it, start again from the current state with P0 (reported).
  if (!t.filter.filter().covariance_ok()) {
    t.filter.reset(t.filter.state(), cfg_.p0, k + 1);
    events.push_back(event(Kind::kCovarianceReset));
  }
  out.lost = t.standing.lost();
  out.held = held != Silence::kNone;
  out.driven = t.standing.driven();
  out.observable = std::abs(out.det_j) > cfg_.observable_threshold;
  out.measured = measured;
  out.nees = in.truth ? std::optional<double>(core::nees(core::estimation_error(*in.truth, est), p)) : std::nullopt;
}

}  // namespace formation::loop
