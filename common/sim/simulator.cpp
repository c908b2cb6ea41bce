#include "formation/sim/simulator.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "formation/loop/camera.h"
#include "formation/loop/command_hold.h"
#include "formation/loop/leader_loop.h"
#include "formation/loop/link.h"
#include "formation/loop/liveness.h"
#include "formation/loop/pairing.h"
#include "formation/loop/plant.h"

namespace formation::sim {

std::optional<std::string> SimOptions::validate() const {
  if (trials < 1) return "trials must be >= 1";
  if (trials > 100000) return "trials must be <= 100000";
  if (history_steps < 1) return "history_steps must be >= 1";
  if (!(paper_state_noise >= 0.0) || !std::isfinite(paper_state_noise))
    return "paper_state_noise must be a finite scale >= 0 (got " + std::to_string(paper_state_noise) + ")";
  for (const auto& f : faults)
    if (auto e = f.validate()) return "fault " + f.to_string() + ": " + *e;
  for (const auto& f : faults)
    if (f.link != "obs" && f.link != "xi" && f.link != "eta" && f.link != "cmd" && f.link != "leader_input" &&
        f.link != "executor")
      return "formation sim models the links obs, xi, eta, cmd and leader_input, and executor faults (got " + f.link +
             ")";
  return std::nullopt;
}

namespace {

/// The leader camera's frame k: (psi_j, xi_j) of every follower.
struct LeaderFrame {
  std::size_t step;
  std::vector<loop::LeaderSighting> seen;
};
struct EtaSample {
  std::size_t step;
  double eta;
};
struct CommandSample {
  std::size_t step;
  core::Velocity u;
};
/// Decentralized: the leader's host's input of step k, u_L for [k, k + 1) (the LeaderInput topic's).
struct LeaderInputSample {
  std::size_t step;
  core::Velocity u;
};

/// One trial: the robots as unicycles moving with what their command rule
/// applies, their geometric cameras, the links between them, and the loop
/// (loop::LeaderLoop), the very code the estimator service runs: centralized
/// one for every follower, fed over the links and its commands sent over them;
/// decentralized one per follower on its host, fed its own camera's angle, the
/// leader camera's and the leader's input over the links, its command applied
/// at once.
class Trial {
 public:
  /// events: where the loop's events go (nullptr: only counted).
  Trial(const scenario::Scenario& sc, const SimOptions& opt, int trial, std::vector<loop::LoopEvent>* events);
  /// Control period k: the cameras at t = k Tc, what reached the leader by
  /// the frame deadline, its loop's cycle, the commands, the robots' motion.
  void step(std::size_t k, StepRow* rows);
  void count(LinkCounts& counts) const;
  /// Adds this trial's leader path figures to sums.
  void add_leader_path(LeaderPath& sums) const;

 private:
  void observe(std::size_t k, double t, double due);
  /// Robot's executor over step k (executor faults; without any, always up).
  netem::ExecutorPhase executor(std::size_t robot, std::size_t k) const {
    return has_executor_faults_ ? netem::executor_phase(opt_.faults, static_cast<std::uint32_t>(robot), k, sc_.tc)
                                : netem::ExecutorPhase::kUp;
  }
  bool down(std::size_t robot, std::size_t k) const { return executor(robot, k) == netem::ExecutorPhase::kDown; }
  void fill(std::size_t k, const core::Velocity& ul, StepRow* rows) const;
  /// Where follower j's (1-based) camera and executor are watched from.
  loop::Liveness& liveness(std::size_t j) { return liveness_[decentralized_ ? j - 1 : 0]; }
  /// Decentralized: each follower's loop cycle k, on what reached its host by `due` [s].
  void step_decentralized(std::size_t k, double due);
  /// Decentralized with active sensing: the leader's host's input of step k.
  /// Decentralized: the leader's host hears the followers' estimates of step k - 1.
  void hear_followers(std::size_t k);
  /// The leader's active sensing (its loop's, or decentralized its host's), nullptr when off.
  const loop::ActiveSensing* leader_sensing() const {
    return decentralized_ ? (host_active_ ? &*host_active_ : nullptr) : loops_[0].active_sensing();
  }
  void add_events(std::size_t follower, const std::vector<loop::LoopEvent>& events);

  const scenario::Scenario& sc_;
  const SimOptions& opt_;
  const int trial_;
  const std::size_t q_;
  const bool decentralized_;
  loop::GeometricCamera camera_;
  /// Centralized: one, every follower's; decentralized: follower i's at i.
  std::vector<loop::LeaderLoop> loops_;
  std::vector<loop::Liveness> liveness_;  ///< as loops_
  std::vector<loop::MeasurementPairing> pairing_;
  std::vector<loop::CommandHold> hold_;  ///< per robot, 0 the leader
  std::vector<loop::WheelSlip> slip_;    ///< per robot: its base's wheel slip
  std::vector<loop::StateNoise> state_noise_;  ///< per follower: the paper's z (SimOptions::paper_state_noise)
  loop::Link leader_link_;
  std::vector<loop::Link> eta_link_, cmd_link_;
  netem::DelayLine<LeaderFrame> leader_line_;
  std::vector<netem::DelayLine<EtaSample>> eta_line_;
  std::vector<netem::DelayLine<CommandSample>> cmd_line_;
  // Decentralized, per follower: the leader camera's frames and the leader's
  // inputs on their way to its host, and the newest input it has.
  std::vector<loop::Link> frame_link_, input_link_;
  std::vector<netem::DelayLine<LeaderFrame>> frame_line_;
  std::vector<netem::DelayLine<LeaderInputSample>> input_line_;
  std::vector<std::optional<LeaderInputSample>> input_known_;
  // Decentralized, the leader's host: active sensing from the followers' estimates as published.
  std::optional<loop::ActiveSensing> host_active_;
  std::optional<loop::RemoteOutlook> remote_;
  std::vector<loop::FollowerInputs> one_in_;
  std::vector<loop::FollowerStep> one_out_;
  std::vector<loop::LoopEvent> one_events_;
  core::Pose leader_;
  std::vector<core::Pose> fp_;
  std::vector<core::Velocity> applied_;  ///< per robot: what it moved with over the last step
  std::vector<core::State> truth_;
  std::vector<loop::FollowerInputs> in_;
  std::vector<loop::FollowerStep> out_;
  std::vector<loop::LoopEvent> events_;
  LeaderFrame frame_;                              ///< the leader camera's, this step
  loop::LeaderMotion leader_motion_;               ///< this step's report of the leader's (stood_from per loop)
  bool has_executor_faults_;
  std::uint64_t lost_ = 0;  ///< followers declared lost
  std::uint64_t held_ = 0;  ///< followers held (decentralized)
  std::vector<loop::LoopEvent>* events_out_;
};

Trial::Trial(const scenario::Scenario& sc, const SimOptions& opt, int trial, std::vector<loop::LoopEvent>* events)
    : sc_(sc),
      opt_(opt),
      trial_(trial),
      q_(sc.follower_count()),
      decentralized_(sc.architecture == loop::Architecture::kDecentralized),
      camera_(sc.d,
              opt.measurement_noise ? loop::CameraNoise::from_variances(sc.psi_noise_var, sc.beta_noise_var)
                                    : loop::CameraNoise{},
              opt.seed, static_cast<std::uint32_t>(trial)),
      pairing_(sc.follower_count(),
               loop::estimator_pairing(opt.estimator == EstimatorKind::kDelayAware, opt.history_steps)),
      hold_(sc.follower_count() + 1, loop::CommandHold(sc.v_max, sc.omega_max, sc.command_timeout)),
      // Decentralized, the frame goes to each follower's host on its own link (frame_link_).
      leader_link_(decentralized_
                       ? loop::Link()
                       : loop::Link(opt.faults, "obs", 0, opt.seed, static_cast<std::uint32_t>(trial))),
      leader_line_(),
      eta_line_(q_ + 1),
      cmd_line_(q_ + 1),
      leader_(sc.leader_initial_pose),
      applied_(q_ + 1, core::Velocity::Zero()),
      truth_(q_),
      in_(q_),
      out_(q_),
      has_executor_faults_(std::any_of(opt.faults.begin(), opt.faults.end(),
                                       [](const netem::LinkFault& f) { return f.link == "executor"; })),
      events_out_(events) {
  const auto tr = static_cast<std::uint32_t>(trial);
  const bool aware = opt.estimator == EstimatorKind::kDelayAware;
  loop::LoopConfig config = sc.loop_config(aware, opt.history_steps);
  config.control_on_truth = opt.control_on_truth;
  config.sigma_min = false;  // no column of states.csv
  const std::vector<core::State> initial = sc.initial_estimates();
  if (!decentralized_) {
    loops_.emplace_back(config, initial, loop::command_lags(sc.architecture, opt.faults, q_, sc.tc, aware));
    liveness_.emplace_back(q_, sc.lost_timeout);
  } else {
    const std::vector<std::size_t> no_lag = loop::command_lags(sc.architecture, opt.faults, 1, sc.tc, aware);
    loops_.reserve(q_);
    for (std::size_t i = 0; i < q_; ++i) {
      loops_.emplace_back(config, std::vector<core::State>{initial[i]}, no_lag);
      liveness_.emplace_back(q_, sc.lost_timeout);
      liveness_.back().watch_leader_input(sc.holds());
    }
  }
  for (std::uint32_t j = 0; j <= q_; ++j) {
    eta_link_.emplace_back(opt.faults, "obs", j, opt.seed, tr);
    cmd_link_.push_back(decentralized_ ? loop::Link() : loop::Link(opt.faults, "cmd", j, opt.seed, tr));
  }
  if (decentralized_) {
    for (std::uint32_t j = 1; j <= q_; ++j) {
      frame_link_.push_back(loop::Link::received_by(opt.faults, "obs", 0, j, opt.seed, tr));
      input_link_.emplace_back(opt.faults, "leader_input", j, opt.seed, tr);
    }
    frame_line_.resize(q_);
    input_line_.resize(q_);
    if (sc.active_sensing.enabled()) {
      host_active_.emplace(sc.active_sensing, sc.tc, config.controller, sc.leader_initial_pose);
      remote_.emplace(config.ekf, q_, sc.lost_timeout);
    }
    input_known_.resize(q_);
    one_in_.resize(1);
    one_out_.resize(1);
  }
  for (std::size_t i = 0; i < q_; ++i) fp_.push_back(sc.follower_initial_pose(i));
  for (std::uint32_t r = 0; r <= q_; ++r)
    slip_.emplace_back(sc.velocity_noise_sd(r), opt.seed, static_cast<std::uint32_t>(trial), r);
  for (std::uint32_t j = 1; j <= q_; ++j)
    state_noise_.emplace_back(sc.ekf_params().q, opt.paper_state_noise, sc.tc, opt.seed,
                              static_cast<std::uint32_t>(trial), j);
}

void Trial::observe(std::size_t k, double t, double due) {
  LeaderFrame& frame = frame_;
  frame.step = k;
  frame.seen.clear();
  for (std::uint32_t j = 1; j <= q_; ++j) {
    const core::TrueView view = core::true_view(leader_, fp_[j - 1], sc_.d);
    truth_[j - 1] = view.state;
    frame.seen.push_back(camera_.leader_sees(view, j, k));
    auto on_eta = [this, j](const EtaSample& e, double at) {
      liveness(j).frame(j, at);
      pairing_[j - 1].follower_half(e.step, e.eta);
    };
    eta_link_[j].send(t, EtaSample{k, camera_.follower_sees(view, j, k)}, eta_line_[j], on_eta);
    eta_line_[j].pop_due(due, on_eta);  // what has reached the leader by this cycle
  }
  if (!decentralized_) {
    auto on_frame = [this](const LeaderFrame& f, double at) {
      liveness_[0].frame(0, at);
      for (std::size_t i = 0; i < q_; ++i) pairing_[i].leader_half(f.step, f.seen[i].psi, f.seen[i].xi);
    };
    leader_link_.send(t, frame, leader_line_, on_frame);
    leader_line_.pop_due(due, on_frame);
    return;
  }
  // Each follower's host receives the leader camera's frame on its own link
  // (the whole frame: the slice of it that is its own is what it reads).
  for (std::size_t i = 0; i < q_; ++i) {
    auto on_frame = [this, i](const LeaderFrame& f, double at) {
      liveness_[i].frame(0, at);
      pairing_[i].leader_half(f.step, f.seen[i].psi, f.seen[i].xi);
    };
    frame_link_[i].send(t, frame, frame_line_[i], on_frame);
    frame_line_[i].pop_due(due, on_frame);
  }
}

void Trial::step(std::size_t k, StepRow* rows) {
  const double tc = sc_.tc, t = static_cast<double>(k) * tc, due = loop::step_deadline(k, tc);
  observe(k, t, due);
  events_.clear();
  // Centralized, the leader's input is its loop's (held after a restart, with
  // active sensing's excitation); decentralized, its host plays the plan.
  if (decentralized_ && host_active_) hear_followers(k);
  const core::Velocity ul =
      loop::leader_input(k, sc_.leader_input(k), !decentralized_ ? &loops_[0] : nullptr,
                         decentralized_ && host_active_ ? &*host_active_ : nullptr, remote_ ? &*remote_ : nullptr, events_);
  // Each executor's pose k, with what its robot moved with over the last step
  // (none from an executor down, nor the first after its restart).
  leader_motion_.moved.clear();
  if (const netem::ExecutorPhase phase = executor(0, k); phase != netem::ExecutorPhase::kDown) {
    for (loop::Liveness& l : liveness_) l.pose(0, k, t);
    if (opt_.applied_inputs && k > 0 && phase == netem::ExecutorPhase::kUp)
      leader_motion_.moved.push_back({k - 1, applied_[0]});
  }
  for (std::size_t i = 0; i < q_; ++i) {
    loop::FollowerInputs& in = in_[i];
    in.moved.clear();
    const netem::ExecutorPhase phase = executor(i + 1, k);
    if (phase != netem::ExecutorPhase::kDown) {
      liveness(i + 1).pose(static_cast<std::uint32_t>(i + 1), k, t);
      // Back: the move over k - 1 was none (its robot stood); up, it reports it.
      if (opt_.applied_inputs && k > 0 && phase == netem::ExecutorPhase::kUp)
        in.moved.push_back({k - 1, applied_[i + 1]});
    }
    in.measured = pairing_[i].take(k);
    in.truth = truth_[i];
    in.desired = sc_.followers[i].desired;
    in.silence = k > 0 ? liveness(i + 1).of(i + 1, due) : loop::Silence::kNone;
    in.last_pose_step = liveness(i + 1).last_pose_step(i + 1);
  }
  if (decentralized_) {
    // The leader's host sends its input of this step to every follower's.
    const LeaderInputSample sample{k, ul};
    for (std::size_t i = 0; i < q_; ++i) {
      auto on_input = [this, i](const LeaderInputSample& u, double at) {
        liveness_[i].leader_input(at);
        if (!input_known_[i] || u.step > input_known_[i]->step) input_known_[i] = u;
      };
      input_link_[i].send(t, sample, input_line_[i], on_input);
      input_line_[i].pop_due(due, on_input);
      // With this step's input in, as a follower's host decides at its cycle.
      in_[i].held = k > 0 ? liveness_[i].held_by(due) : loop::Silence::kNone;
    }
    step_decentralized(k, due);
  } else {
    leader_motion_.stood_from = k > 0 ? liveness_[0].stood_from(0, due) : std::nullopt;
    loops_[0].step(k, ul, leader_motion_, in_, out_, events_);
  }
  if (k == 0)
    for (auto& l : liveness_) l.started(due);
  for (const auto& e : events_) {
    lost_ += e.kind == loop::LoopEvent::Kind::kLost;
    held_ += e.kind == loop::LoopEvent::Kind::kHeld;
  }
  if (events_out_) events_out_->insert(events_out_->end(), events_.begin(), events_.end());
  fill(k, ul, rows);
  // Each robot's command rule over [t, t + Tc): the commands that reached it by
  // the deadline. An executor down loses them and its robot stands; back, it
  // starts afresh from this step (loop::CommandHold::restart).
  for (std::size_t r = 0; r <= q_; ++r) {
    const netem::ExecutorPhase phase = executor(r, k);
    const bool is_down = phase == netem::ExecutorPhase::kDown;
    if (phase == netem::ExecutorPhase::kBack) hold_[r].restart(k, t);
    auto on_command = [this, r, is_down](const CommandSample& c, double at) {
      if (!is_down) hold_[r].offer(c.step, c.u, at);
    };
    cmd_link_[r].send(t, CommandSample{k, r == 0 ? ul : out_[r - 1].command}, cmd_line_[r], on_command);
    cmd_line_[r].pop_due(due, on_command);
    applied_[r] = is_down ? core::Velocity::Zero() : hold_[r].for_step(k, t + tc).u;
  }
  // Each base moves with what was applied plus its wheels' slip (which what it reports does not see).
  for (std::size_t i = 0; i < q_; ++i)
    if (!down(i + 1, k)) fp_[i] = core::unicycle_step(fp_[i], slip_[i + 1].moved(k, applied_[i + 1]), tc);
  if (!down(0, k)) leader_ = core::unicycle_step(leader_, slip_[0].moved(k, applied_[0]), tc);
  // The paper's z, on the state: the follower's pose moved to where s + Tc z puts it.
  for (std::size_t i = 0; i < q_; ++i)
    if (state_noise_[i].pushes() && !down(i + 1, k))
      fp_[i] =
          core::follower_pose(leader_, state_noise_[i].pushed(k, core::relative_state(leader_, fp_[i], sc_.d)), sc_.d);
}

void Trial::step_decentralized(std::size_t k, double due) {
  for (std::size_t i = 0; i < q_; ++i) {
    // Follower i's host: the newest leader input it has (none yet: the leader
    // standing) for the law and the prediction; what the leader's executor
    // reports it moved with (its pose topic, as centralized) revises the
    // filter's past steps.
    const core::Velocity ul = input_known_[i] ? input_known_[i]->u : core::Velocity::Zero();
    one_events_.clear();
    loops_[i].leader_command(k, ul, one_events_);
    std::swap(one_in_[0], in_[i]);
    leader_motion_.stood_from = k > 0 ? liveness_[i].stood_from(0, due) : std::nullopt;
    loops_[i].step(k, ul, leader_motion_, one_in_, one_out_, one_events_);
    std::swap(one_in_[0], in_[i]);
    out_[i] = one_out_[0];
    add_events(i + 1, one_events_);
  }
}

void Trial::hear_followers(std::size_t k) {
  // What the followers' hosts published last step (no link delay modelled on
  // the estimates: in lockstep the leader's host waits for them).
  for (std::size_t i = 0; k > 0 && i < q_; ++i)
    remote_->heard(i, k - 1, out_[i].estimate, out_[i].covariance, in_[i].desired, out_[i].driven);
}

void Trial::add_events(std::size_t follower, const std::vector<loop::LoopEvent>& events) {
  for (loop::LoopEvent e : events) {
    if (e.follower != 0) e.follower = follower;  // its loop's only follower
    events_.push_back(e);
  }
}

void Trial::fill(std::size_t k, const core::Velocity& ul, StepRow* rows) const {
  for (std::size_t i = 0; i < q_; ++i) {
    StepRow& r = rows[i];
    r.trial = trial_;
    r.step = k;
    r.t = static_cast<double>(k) * sc_.tc;
    r.follower = static_cast<int>(i) + 1;
    r.leader = leader_;
    r.follower_pose = fp_[i];
    r.truth = truth_[i];
    r.estimate = out_[i].estimate;
    r.det_j = out_[i].det_j;
    r.nees = out_[i].nees.value_or(std::numeric_limits<double>::quiet_NaN());
    // The plan's (0 while the leader stands held), as the phases are the planned path's.
    r.omega_l = ul(1) == 0.0 ? 0.0 : sc_.leader_input(k)(1);
    r.desired = in_[i].desired;
    r.sd_rho = std::sqrt(std::max(0.0, out_[i].covariance(0, 0)));
    r.leader_step = loop::leader_step_info(leader_sensing(), ul);
  }
}

void Trial::add_leader_path(LeaderPath& sums) const {
  const loop::ActiveSensing* a = leader_sensing();
  sums.cross_track_rms += a ? a->stats().cross_track_rms() : 0.0;
  sums.path_length_ratio += a ? a->stats().path_length_ratio() : 1.0;
  sums.active_sensing_on += a ? a->stats().on_fraction() : 0.0;
}

void Trial::count(LinkCounts& c) const {
  loop::LinkCounts links;
  leader_link_.count(links);
  for (std::size_t j = 0; j <= q_; ++j) {
    eta_link_[j].count(links);
    cmd_link_[j].count(links);
  }
  for (const auto& l : frame_link_) l.count(links);
  for (const auto& l : input_link_) l.count(links);
  c.sent += links.sent;
  c.dropped += links.dropped;
  for (std::size_t i = 0; i < q_; ++i) {
    const loop::LeaderLoop& l = loops_[decentralized_ ? i : 0];
    c.late_fused += l.filter(decentralized_ ? 0 : i).stats().late;
    c.unpaired += pairing_[i].unpaired();
  }
  for (const auto& l : loops_) c.too_old += l.too_old();
  for (const auto& h : hold_) {
    c.watchdog_stops += h.watchdog_stops();
    c.saturated_steps += h.saturated_steps();
  }
  c.lost += lost_;
  c.held += held_;
}

/// One trial, filling rows[0, steps * q). Every draw is keyed by (seed,
/// trial, ...), so trials are independent of how many run before them.
void run_trial(const scenario::Scenario& sc, const SimOptions& opt, int trial, StepRow* rows, LinkCounts& counts,
               LeaderPath& leader, std::vector<loop::LoopEvent>* events) {
  Trial run(sc, opt, trial, events);
  const std::size_t q = sc.follower_count();
  for (std::size_t k = 0; k < sc.steps(); ++k) run.step(k, rows + k * q);
  run.count(counts);
  run.add_leader_path(leader);
}

}  // namespace

SimResult simulate(const scenario::Scenario& sc, const SimOptions& opt) {
  if (auto e = scenario::check_architecture(sc, opt.faults)) throw std::invalid_argument(sc.source + ": " + *e);
  if (sc.architecture == loop::Architecture::kCentralized)
    for (const auto& f : opt.faults)
      if (f.link == "leader_input")
        throw std::invalid_argument(sc.source + ": centralized, the leader's input is the leader loop's own (" +
                                    f.to_string() + " is a decentralized link)");
  SimResult out;
  const std::size_t q = sc.follower_count();
  const std::size_t per_trial = sc.steps() * q;
  const double rows = static_cast<double>(per_trial) * opt.trials;
  if (rows > static_cast<double>(kMaxRows))
    throw std::length_error(sc.source + ": " + std::to_string(sc.steps()) + " steps x " + std::to_string(q) +
                            " followers x " + std::to_string(opt.trials) + " trials is " +
                            std::to_string(static_cast<long long>(rows)) + " rows to hold, more than " +
                            std::to_string(kMaxRows) + ": shorten duration, or run fewer trials or followers");
  if (opt.keep_rows) out.rows.reserve(static_cast<std::size_t>(opt.trials) * per_trial);
  Summarizer summary(opt.trials, std::max<std::size_t>(q, 1), sc.steps());
  LeaderPath leader_sums{0.0, 0.0, 0.0};
  std::vector<StepRow> trial_rows;
  double loop_seconds = 0.0;  // the trials alone: not the summary, the copies or on_trial
  for (int trial = 0; trial < opt.trials; ++trial) {
    trial_rows.resize(per_trial);
    const auto t0 = std::chrono::steady_clock::now();
    run_trial(sc, opt, trial, trial_rows.data(), out.links, leader_sums, trial == 0 ? &out.events : nullptr);
    loop_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    summary.add(trial_rows.data(), trial_rows.data() + per_trial);
    if (opt.keep_rows) out.rows.insert(out.rows.end(), trial_rows.begin(), trial_rows.end());
    if (opt.on_trial) opt.on_trial(trial, trial_rows);
  }
  out.summary = summary.finish();
  out.summary.wall_seconds = loop_seconds;
  out.leader = {leader_sums.cross_track_rms / opt.trials, leader_sums.path_length_ratio / opt.trials,
                leader_sums.active_sensing_on / opt.trials};
  return out;
}

}  // namespace formation::sim
