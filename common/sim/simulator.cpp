#include "formation/sim/simulator.h"

#include <algorithm>
#include <chrono>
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
  for (const auto& f : faults)
    if (auto e = f.validate()) return "fault " + f.to_string() + ": " + *e;
  for (const auto& f : faults)
    if (f.link != "obs" && f.link != "xi" && f.link != "eta" && f.link != "cmd" && f.link != "executor")
      return "formation sim models the links obs, xi, eta and cmd, and executor faults (got " + f.link + ")";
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

/// One trial: the robots as unicycles moving with what their command rule
/// applies, their geometric cameras, the links between them, and the leader's
/// loop (loop::LeaderLoop), the very code the estimator service runs.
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

  const scenario::Scenario& sc_;
  const SimOptions& opt_;
  const int trial_;
  const std::size_t q_;
  loop::GeometricCamera camera_;
  loop::LeaderLoop loop_;
  loop::Liveness liveness_;
  std::vector<loop::MeasurementPairing> pairing_;
  std::vector<loop::CommandHold> hold_;  ///< per robot, 0 the leader
  std::vector<loop::WheelSlip> slip_;    ///< per robot: its base's wheel slip
  loop::Link leader_link_;
  std::vector<loop::Link> eta_link_, cmd_link_;
  netem::DelayLine<LeaderFrame> leader_line_;
  std::vector<netem::DelayLine<EtaSample>> eta_line_;
  std::vector<netem::DelayLine<CommandSample>> cmd_line_;
  core::Pose leader_;
  std::vector<core::Pose> fp_;
  std::vector<core::Velocity> applied_;  ///< per robot: what it moved with over the last step
  std::vector<core::State> truth_;
  std::vector<loop::FollowerInputs> in_;
  std::vector<loop::FollowerStep> out_;
  std::vector<loop::LoopEvent> events_;
  LeaderFrame frame_;                              ///< the leader camera's, this step
  std::vector<core::AppliedReport> leader_moved_;  ///< this step's report of the leader's
  bool has_executor_faults_;
  std::uint64_t lost_ = 0;  ///< followers declared lost
  std::vector<loop::LoopEvent>* events_out_;
};

Trial::Trial(const scenario::Scenario& sc, const SimOptions& opt, int trial, std::vector<loop::LoopEvent>* events)
    : sc_(sc),
      opt_(opt),
      trial_(trial),
      q_(sc.follower_count()),
      camera_(sc.d,
              opt.measurement_noise ? loop::CameraNoise::from_variances(sc.psi_noise_var, sc.beta_noise_var)
                                    : loop::CameraNoise{},
              opt.seed, static_cast<std::uint32_t>(trial)),
      loop_(
          [&] {
            loop::LoopConfig c = sc.loop_config(opt.estimator == EstimatorKind::kDelayAware, opt.history_steps);
            c.control_on_truth = opt.control_on_truth;
            c.sigma_min = false;  // no column of states.csv
            return c;
          }(),
          sc.initial_estimates(),
          loop::command_lags(opt.faults, sc.follower_count(), sc.tc, opt.estimator == EstimatorKind::kDelayAware)),
      liveness_(sc.follower_count(), sc.lost_timeout),
      pairing_(sc.follower_count(), loop::MeasurementPairing(opt.estimator == EstimatorKind::kDelayAware
                                                                 ? loop::MeasurementPairing::Rule::kByStep
                                                                 : loop::MeasurementPairing::Rule::kNewest,
                                                             opt.history_steps)),
      hold_(sc.follower_count() + 1, loop::CommandHold(sc.v_max, sc.omega_max, sc.command_timeout)),
      leader_link_(opt.faults, "obs", 0, opt.seed, static_cast<std::uint32_t>(trial)),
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
  for (std::uint32_t j = 0; j <= q_; ++j) {
    eta_link_.emplace_back(opt.faults, "obs", j, opt.seed, static_cast<std::uint32_t>(trial));
    cmd_link_.emplace_back(opt.faults, "cmd", j, opt.seed, static_cast<std::uint32_t>(trial));
  }
  for (std::size_t i = 0; i < q_; ++i) fp_.push_back(sc.follower_initial_pose(i));
  for (std::uint32_t r = 0; r <= q_; ++r)
    slip_.emplace_back(sc.velocity_noise_sd(r), opt.seed, static_cast<std::uint32_t>(trial), r);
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
      liveness_.frame(j, at);
      pairing_[j - 1].follower_half(e.step, e.eta);
    };
    eta_link_[j].send(t, EtaSample{k, camera_.follower_sees(view, j, k)}, eta_line_[j], on_eta);
    eta_line_[j].pop_due(due, on_eta);  // what has reached the leader by this cycle
  }
  auto on_frame = [this](const LeaderFrame& f, double at) {
    liveness_.frame(0, at);
    for (std::size_t i = 0; i < q_; ++i) pairing_[i].leader_half(f.step, f.seen[i].psi, f.seen[i].xi);
  };
  leader_link_.send(t, frame, leader_line_, on_frame);
  leader_line_.pop_due(due, on_frame);
}

void Trial::step(std::size_t k, StepRow* rows) {
  const double tc = sc_.tc, t = static_cast<double>(k) * tc, due = t + loop::kFrameWait * tc;
  observe(k, t, due);
  events_.clear();
  const core::Velocity ul = loop_.leader_command(k, sc_.leader_input(k), events_);
  // Each executor's pose k, with what its robot moved with over the last step
  // (none from an executor down, nor the first after its restart).
  leader_moved_.clear();
  if (opt_.applied_inputs && k > 0) leader_moved_.push_back({k - 1, applied_[0]});
  for (std::size_t i = 0; i < q_; ++i) {
    loop::FollowerInputs& in = in_[i];
    in.moved.clear();
    const netem::ExecutorPhase phase = executor(i + 1, k);
    if (phase != netem::ExecutorPhase::kDown) {
      liveness_.pose(static_cast<std::uint32_t>(i + 1), k, t);
      // Back: the move over k - 1 was none (its robot stood); up, it reports it.
      if (opt_.applied_inputs && k > 0 && phase == netem::ExecutorPhase::kUp)
        in.moved.push_back({k - 1, applied_[i + 1]});
    }
    in.measured = pairing_[i].take(k);
    in.truth = truth_[i];
    in.desired = sc_.followers[i].desired;
    in.silence = k > 0 ? liveness_.of(i + 1, due) : loop::Silence::kNone;
    in.last_pose_step = liveness_.last_pose_step(i + 1);
  }
  loop_.step(k, ul, leader_moved_, in_, out_, events_);
  if (k == 0) liveness_.started(due);
  for (const auto& e : events_) lost_ += e.kind == loop::LoopEvent::Kind::kLost;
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
  leader_ = core::unicycle_step(leader_, slip_[0].moved(k, applied_[0]), tc);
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
  }
}

void Trial::add_leader_path(LeaderPath& sums) const {
  const loop::ActiveSensing* a = loop_.active_sensing();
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
  c.sent += links.sent;
  c.dropped += links.dropped;
  for (std::size_t i = 0; i < q_; ++i) {
    c.late_fused += loop_.filter(i).stats().late;
    c.unpaired += pairing_[i].unpaired();
  }
  c.too_old += loop_.too_old();
  for (const auto& h : hold_) {
    c.watchdog_stops += h.watchdog_stops();
    c.saturated_steps += h.saturated_steps();
  }
  c.lost += lost_;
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
