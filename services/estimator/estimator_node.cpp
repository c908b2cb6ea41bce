#include "estimator_node.h"

#include <algorithm>
#include <cmath>
#include <iostream>

#include "formation/core/angles.h"
#include "formation/core/nees.h"
#include "formation/core/observability.h"

namespace formation {

std::optional<std::string> EstimatorConfig::validate() const {
  if (auto e = service.validate()) return e;
  if (!(frame_wait > 0.0 && frame_wait < 1.0))
    return "--frame-wait must be in (0, 1) control periods (got " + std::to_string(frame_wait) + ")";
  if (history < 1 || history > 100000) return "--history must be in [1, 100000] steps (got " + std::to_string(history) + ")";
  if (!(settle_range_sd > 0.0 && settle_range_sd <= 1.0))
    return "--settle-range-sd must be in (0, 1] (got " + std::to_string(settle_range_sd) + ")";
  if (!(settle_max >= 0.0 && settle_max <= 60.0))
    return "--settle-max must be in [0, 60] s (got " + std::to_string(settle_max) + ")";
  if (!(observable_threshold >= 0.0))
    return "--observable-threshold must be >= 0 (got " + std::to_string(observable_threshold) + ")";
  return std::nullopt;
}

namespace {
constexpr std::uint32_t kEstimatorSource = 0;
constexpr double kMaxSetpointRange = 1000.0;  ///< [m]: beyond any camera's reach
constexpr const char* kExecutorSilent = "executor silent";
/// The control step of a sample stamped t [s] (a finite t within the stamp horizon), 0 before the run.
std::size_t step_at(double t, double tc) { return static_cast<std::size_t>(std::max(0L, std::lround(t / tc))); }
}  // namespace

std::size_t EstimatorNode::filter_history() const {
  // A silent executor is noticed lost_timeout after its last pose (plus a late
  // cycle or two): the steps since must still be held to be redone.
  const auto rewind = static_cast<std::size_t>(std::ceil(2.0 * sc_.lost_timeout / sc_.tc)) + 2;
  return cfg_.delay_aware ? std::max(cfg_.history, rewind) : rewind;
}

EstimatorNode::EstimatorNode(const EstimatorConfig& config)
    : cfg_(runtime::validated(config)),
      sc_(scenario::load_scenario(cfg_.service.scenario)),
      clock_(cfg_.service.epoch_ns, cfg_.service.time_scale),
      ctrl_(sc_.controller_config()),
      frames_(runtime::stamp_horizon(sc_.tc)),
      poses_(runtime::stamp_horizon(sc_.tc)),
      command_stamp_(kEstimatorSource),
      leader_stamp_(kEstimatorSource),
      estimate_stamp_(kEstimatorSource),
      participant_(transport::participant_config(cfg_.service, "estimator")),
      leader_writer_(participant_, transport::topics::kLeaderInput, transport::QosKind::kStream, 256),
      estimate_writer_(participant_, transport::topics::kEstimate, transport::QosKind::kStream, 256),
      heartbeat_(participant_, transport::Role::kEstimator, 0) {
  for (const auto& f : sc_.followers) {
    desired_.push_back(f.desired);
    bank_.emplace_back(core::FollowerEkf(sc_.ekf_params(), f.initial_estimate, sc_.p0()), filter_history());
  }
  halves_.resize(sc_.follower_count());
  last_fused_.assign(sc_.follower_count(), {-1e300, -1e300});
  standing_.assign(sc_.follower_count(),
                   core::FollowerStanding(static_cast<std::size_t>(std::ceil(cfg_.settle_max / sc_.tc)),
                                          cfg_.settle_range_sd));
  last_frame_.assign(sc_.follower_count() + 1, 0.0);
  last_pose_.assign(sc_.follower_count() + 1, -1e300);
  last_pose_step_.assign(sc_.follower_count() + 1, 0);
  moved_.assign(sc_.follower_count() + 1, {});
  moved_now_.assign(sc_.follower_count() + 1, {});
  const auto& faults = participant_.config().faults;
  for (std::uint32_t j = 0; j <= sc_.follower_count(); ++j) {
    // A camera whose frames are delayed on purpose is not waited for.
    wait_for_camera_.push_back(netem::find_fault(faults, "obs", j) == nullptr);
    const netem::LinkFault* cmd = netem::find_fault(faults, "cmd", j);
    const double nominal = cmd ? cmd->delay + (cmd->dist == netem::Jitter::kExponential ? cmd->jitter : 0.0) : 0.0;
    expected_inputs_.emplace_back(cfg_.delay_aware ? core::action_lag(nominal, sc_.tc) : 0);
  }
  // The readers last: their callbacks may run as soon as they exist, on the state above.
  using transport::QosKind;
  for (std::uint32_t j = 0; j <= sc_.follower_count(); ++j) {
    command_writers_.push_back(
        std::make_unique<transport::Writer<msg::VelocityCommand>>(participant_, transport::topics::command(j),
                                                                  QosKind::kStream, 256));
    obs_readers_.push_back(std::make_unique<transport::Reader<msg::Observations>>(
        participant_, transport::topics::observations(j), QosKind::kStream,
        [this, j](const msg::Observations& o) { on_observations(o, j); }, 8));
    pose_readers_.push_back(std::make_unique<transport::Reader<msg::RobotPose>>(
        participant_, transport::topics::pose(j), QosKind::kStream, [this, j](const msg::RobotPose& p) { on_pose(p, j); },
        8));
  }
  setpoint_reader_ = std::make_unique<transport::Reader<msg::FormationSetpoint>>(
      participant_, transport::topics::kSetpoint, QosKind::kState,
      [this](const msg::FormationSetpoint& s) { on_setpoint(s); }, 8);
}

void EstimatorNode::on_observations(const msg::Observations& o, std::uint32_t topic_robot) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++counters_.received;
  estimator::FrameIntake in = estimator::read_frame(o, topic_robot);
  if (!in.valid) {
    ++counters_.rejected;
    return;
  }
  counters_.rejected += in.rejected;
  Frame& fr = in.angles;
  // Whether this camera's frame of the awaited step is in yet (before the offer).
  const bool was_in = frame_in(o.robot(), awaited_);
  if (cfg_.delay_aware && std::isfinite(o.capture_time()) && std::abs(o.capture_time() - clock_.now()) <= runtime::stamp_horizon(sc_.tc)) {
    // Keep each step's halves until both are in, whatever their order of arrival.
    const std::size_t step = step_at(o.capture_time(), sc_.tc);
    if (o.robot() == 0) {
      for (std::size_t i = 0; i < halves_.size(); ++i)
        if (auto l = estimator::leader_half(fr, static_cast<int>(i + 1))) halves_[i][step].leader = l;
    } else if (auto eta = estimator::follower_half(fr)) {
      halves_[o.robot() - 1][step].eta = eta;
    }
  }
  if (const auto r = frames_.offer(o.robot(), std::move(fr), o.capture_time(), clock_.now());
      r != runtime::Offer::kAccepted) {
    if (!cfg_.delay_aware) ++counters_.rejected;  // stale, duplicate, or an implausible capture time
    ++(r == runtime::Offer::kStale ? refused_.stale_frames : refused_.implausible_frames);
    return;
  }
  const double now = clock_.now();
  if (now - last_frame_[o.robot()] > sc_.lost_timeout)
    std::cout << "estimator: camera " << o.robot() << " frames again at t = " << now << " s (capture "
              << o.capture_time() << " s)\n";
  last_frame_[o.robot()] = now;
  if (!was_in && frame_in(o.robot(), awaited_) && wait_for_camera_[o.robot()] && awaited_missing_ > 0 &&
      --awaited_missing_ == 0)
    frame_arrived_.notify_one();
}

bool EstimatorNode::frame_in(std::uint32_t camera, double t) const {
  const auto* e = frames_.find(camera);
  return e && e->time >= t - 0.25 * sc_.tc;
}

void EstimatorNode::on_pose(const msg::RobotPose& p, std::uint32_t topic_robot) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++counters_.received;
  const bool moved_ok =
      !p.applied_valid() || core::is_plausible(core::Velocity(p.applied_v(), p.applied_omega()), sc_.v_max, sc_.omega_max);
  if (!core::is_plausible({p.x(), p.y(), p.theta()}) || !moved_ok || p.robot() != topic_robot ||
      p.header().source() != p.robot()) {
    ++counters_.rejected;
    ++refused_.bad_poses;
    return;
  }
  if (const auto r = poses_.offer(p.robot(), core::Pose{p.x(), p.y(), p.theta()}, p.header().sim_time(), clock_.now());
      r != runtime::Offer::kAccepted) {
    ++counters_.rejected;
    ++(r == runtime::Offer::kStale ? refused_.stale_poses : refused_.bad_poses);
    return;
  }
  last_pose_[p.robot()] = clock_.now();
  const std::size_t step = step_at(p.header().sim_time(), sc_.tc);
  last_pose_step_[p.robot()] = std::max(last_pose_step_[p.robot()], step);
  if (cfg_.applied_inputs && p.applied_valid() && step > 0) {
    auto& m = moved_[p.robot()];
    m.push_back({step - 1, core::Velocity(p.applied_v(), p.applied_omega())});
    // Taken out every cycle; bounded for a run whose cycles have not begun.
    if (m.size() > filter_history()) m.erase(m.begin());
  }
}

void EstimatorNode::on_setpoint(const msg::FormationSetpoint& s) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++counters_.received;
  if (s.follower() < 1 || s.follower() > desired_.size() || !(s.rho() > 0.0) || !(s.rho() <= kMaxSetpointRange) ||
      !std::isfinite(s.psi())) {
    ++counters_.rejected;
    return;
  }
  desired_[s.follower() - 1] = core::Setpoint(s.rho(), core::wrap_angle(s.psi()));
}

EstimatorNode::CycleInputs EstimatorNode::inputs(std::size_t robot, double t) {
  const double tol = 0.5 * sc_.tc;
  CycleInputs in;
  if (cfg_.delay_aware) {
    auto& h = halves_[robot - 1];
    const auto k = static_cast<std::size_t>(std::lround(t / sc_.tc));
    for (auto it = h.begin(); it != h.end();) {
      if (it->first > k) break;  // not the filter's yet
      if (it->second.leader && it->second.eta) {
        const auto& [psi, xi] = *it->second.leader;
        in.late.emplace_back(it->first, core::output_from_view_angles(psi, xi, *it->second.eta));
        it = h.erase(it);
      } else if (it->first + cfg_.history < k) {
        it = h.erase(it);  // the other half never came in time
      } else {
        ++it;
      }
    }
  } else {
    // The paper's rule: the newest leader frame and the newest eta, taken as
    // current, once both have come since this follower's last fusion.
    const auto* leader = frames_.find(0);
    const auto* follower = frames_.find(static_cast<std::uint32_t>(robot));
    auto& used = last_fused_[robot - 1];
    if (leader && follower && leader->time > used.first && follower->time > used.second) {
      in.y = estimator::output_of(leader->value, follower->value, static_cast<int>(robot));
      if (in.y) used = {leader->time, follower->time};
    }
  }
  const core::Pose* pl = poses_.at(0, t, tol);
  const core::Pose* pf = poses_.at(static_cast<std::uint32_t>(robot), t, tol);
  if (pl && pf) in.truth = core::relative_state(*pl, *pf, sc_.d);
  return in;
}

void EstimatorNode::publish_command(std::size_t robot, const core::Velocity& u, double t) {
  msg::VelocityCommand c;
  c.robot(static_cast<std::uint32_t>(robot));
  command_stamp_(c.header(), t);
  c.v(u(0));
  c.omega(u(1));
  command_writers_[robot]->write(c);
}

void EstimatorNode::cycle(std::size_t k) {
  const double tc = sc_.tc, d = sc_.d, t = k * tc;
  const std::size_t q = sc_.follower_count();
  // After a restart the leader holds until every follower is tracked again.
  if (hold_leader_ &&
      std::none_of(standing_.begin(), standing_.end(), [](const core::FollowerStanding& f) { return f.lost(); })) {
    hold_leader_ = false;
    std::cout << "estimator: every follower tracked at t = " << t << " s: the leader goes on\n";
  }
  const core::Velocity ul = hold_leader_ ? core::Velocity::Zero() : sc_.leader_input(k);
  publish_command(0, ul, t);
  msg::LeaderInput li;
  leader_stamp_(li.header(), t);
  li.v(ul(0));
  li.omega(ul(1));
  leader_writer_.write(li);

  std::vector<CycleInputs> in(q);
  std::vector<core::Setpoint> desired;
  std::vector<const char*> silent(q, nullptr);  // why a follower is lost, if it is
  std::vector<std::size_t> pose_step(q);         // of its executor's newest pose
  std::uint64_t safety = 0;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    awaited_ = t;
    awaited_missing_ = 0;
    for (std::uint32_t j = 0; j <= q; ++j) awaited_missing_ += wait_for_camera_[j] && !frame_in(j, t);
    const bool complete =
        clock_.wait_until(frame_arrived_, lock, t + cfg_.frame_wait * tc, [&] { return awaited_missing_ == 0; });
    awaited_ = std::numeric_limits<double>::quiet_NaN();
    counters_.missed_deadlines += !complete;
    for (std::size_t i = 0; i < q; ++i) in[i] = inputs(i + 1, t);
    for (std::size_t j = 0; j <= q; ++j) {
      auto& all = moved_[j];
      const auto due = std::find_if(all.begin(), all.end(), [k](const core::AppliedReport& r) { return r.step >= k; });
      moved_now_[j].assign(all.begin(), due);
      all.erase(all.begin(), due);
    }
    desired = desired_;
    // A follower is lost when its executor (once heard from), or its camera
    // or the leader's, has been silent too long. The executor first: a
    // simulated camera draws from the executor's poses, so it falls silent too.
    const double now = clock_.now();
    for (std::size_t i = 0; i < q && k > first_step_; ++i) {
      pose_step[i] = last_pose_step_[i + 1];
      if (last_pose_[i + 1] > -1e299 && now - last_pose_[i + 1] > sc_.lost_timeout)
        silent[i] = kExecutorSilent;
      else if (now - last_frame_[0] > sc_.lost_timeout || now - last_frame_[i + 1] > sc_.lost_timeout)
        silent[i] = "camera silent";
    }
  }
  expected_inputs_[0].issue(ul);
  for (std::size_t i = 0; i < q; ++i) {
    const std::size_t robot = i + 1;
    bool measured = false;
    // What the robots moved with over the steps since the last cycle, in place of what was assumed.
    core::revise_applied(bank_[i], moved_now_[robot], moved_now_[0]);
    // Back: re-initialised from its first fresh measurement (range kept: a
    // single frame does not observe it), then fused as usual.
    std::optional<core::Output> fresh = in[i].y;
    if (!in[i].late.empty()) fresh = in[i].late.back().second;
    const auto change = standing_[i].on_cycle(k, silent[i] != nullptr, fresh.has_value());
    if (change == core::FollowerStanding::Change::kLost) {
      ++safety;
      std::cout << "estimator: follower " << robot << " lost at t = " << t << " s (" << silent[i] << "): stopping it";
      if (silent[i] == kExecutorSilent) {
        // Since its last pose the filter has predicted it moving on the commands
        // sent, while its executor was dead and the robot standing (stopped by
        // its watchdog, within command_timeout): redo those steps stopped, or the
        // range it is re-initialised with when back is off by v x lost_timeout.
        const std::size_t from = pose_step[i] + 1;
        const bool whole = bank_[i].revise_follower_input(from, core::Velocity::Zero());
        std::cout << "; its filter re-predicted from t = " << from * tc << " s with the robot stopped"
                  << (whole ? "" : " (from the oldest step held: the history is shorter)");
      }
      std::cout << "\n";
    } else if (change == core::FollowerStanding::Change::kBack) {
      const core::State& last = bank_[i].state();
      reinitialise(i, core::State(last(0), (*fresh)(0), (*fresh)(1)), k);
      ++safety;
      in[i].late.clear();
      in[i].y.reset();
      measured = true;
      std::cout << "estimator: follower " << robot << " back at t = " << t
                << " s: filter re-initialised (range kept at " << last(0) << " m"
                << (in[i].truth ? ", true " + std::to_string((*in[i].truth)(0)) + " m" : std::string()) << ")\n";
    }
    if (standing_[i].lost()) {
      // Nothing to fuse; the robot is told to stop (below).
    } else if (cfg_.delay_aware) {
      for (const auto& [step, y] : in[i].late) {
        const auto r = bank_[i].fuse(step, y);
        measured |= r == core::DelayAwareEkf::Fusion::kFused;
        if (r == core::DelayAwareEkf::Fusion::kTooOld) {
          ++too_old_;
          std::lock_guard<std::mutex> lock(mutex_);
          ++counters_.rejected;  // older than the history reaches
        }
      }
    } else {
      // Fused as current whenever it was taken (the paper's rule).
      measured = in[i].y && bank_[i].fuse(bank_[i].step(), *in[i].y) == core::DelayAwareEkf::Fusion::kFused;
    }
    const core::State est = bank_[i].state();
    const Eigen::Matrix3d p = bank_[i].covariance();
    const core::InputMatrix g = core::input_matrix(est, d);
    if (const auto settle = standing_[i].on_filtered(k, bank_[i].filter());
        settle != core::FollowerStanding::Change::kNone) {
      std::cout << "estimator: follower " << robot << " range "
                << (settle == core::FollowerStanding::Change::kSettled ? "settled" : "not settled") << " at t = " << t
                << " s (sd " << std::sqrt(p(0, 0)) << " m of " << est(0) << " m"
                << (in[i].truth ? ", true " + std::to_string((*in[i].truth)(0)) + " m" : std::string())
                << "): the controller takes it\n";
    }
    core::Velocity uf;
    if (!standing_[i].driven()) {
      uf = core::Velocity::Zero();
    } else if (expected_inputs_[robot].lag() > 0) {
      // The command acts lag steps from now: apply the law to the state forecast for then.
      const core::State s = core::forecast(est, k, expected_inputs_[robot], expected_inputs_[0], d, tc);
      uf = ctrl_.command(s, core::input_matrix(s, d), desired[i], core::Setpoint::Zero(), ul);
    } else {
      uf = ctrl_.command(est, g, desired[i], core::Setpoint::Zero(), ul);
    }
    expected_inputs_[robot].issue(uf);
    publish_command(robot, uf, t);
    msg::FollowerEstimate e;
    e.follower(static_cast<std::uint32_t>(robot));
    estimate_stamp_(e.header(), t);
    e.rho(est(0));
    e.psi(est(1));
    e.beta(est(2));
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) e.covariance()[3 * r + c] = p(r, c);
    e.eoj_sigma_min(core::observability(est, uf, ul, d).sigma_min);
    // The prediction to t + Tc under the inputs applied over this period gives psi_dot for det(Jbar).
    const core::Velocity pf = expected_inputs_[robot].applied(k), pl = expected_inputs_[0].applied(k);
    const core::Linearization lin = bank_[i].predict(g, pf, pl);
    e.det_j(core::det_jbar_from_rate(est, lin.rate, pl));
    // The covariance must stay symmetric positive definite; if numerics broke
    // it, start again from the current state with P0 (counted).
    if (!bank_[i].filter().covariance_ok()) {
      reinitialise(i, bank_[i].state(), k + 1);
      ++safety;
      std::cout << "estimator: follower " << robot << " covariance not positive definite at t = " << t
                << " s: filter reset\n";
    }
    e.lost(standing_[i].lost());
    e.observable(std::abs(e.det_j()) > cfg_.observable_threshold);
    e.measured(measured);
    e.nees_valid(in[i].truth.has_value());
    e.nees(in[i].truth ? core::nees(core::estimation_error(*in[i].truth, est), p) : 0.0);
    e.rho_des(desired[i](0));
    e.psi_des(desired[i](1));
    e.leader_omega(ul(1));
    estimate_writer_.write(e);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  counters_.safety_events += safety;
  if (clock_.now() > t + tc) ++counters_.missed_deadlines;  // commands out after the period they are for
}

void EstimatorNode::reinitialise(std::size_t i, const core::State& s0, std::size_t step) {
  bank_[i].reset(s0, sc_.p0(), step);
}

std::uint64_t EstimatorNode::commands_written() const {
  std::uint64_t n = 0;
  for (const auto& w : command_writers_) n += w->written();
  return n;
}

int EstimatorNode::run() {
  auto health = [&](double t) {
    transport::HealthCounters c;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      c = counters_;
    }
    c.published = commands_written() + leader_writer_.written() + estimate_writer_.written();
    heartbeat_.publish(t, c);
    return c;
  };
  // The first heartbeat, before the run, opens the transport to every peer (a
  // shared-memory port's first message blocks about 1/3 s: Heartbeat); it
  // must not fall on the first control cycle.
  runtime::await_discovery("estimator", clock_, cfg_.service.start_dir, [&]() -> std::optional<std::string> {
    const int readers = 1 + (cfg_.service.recorder ? 1 : 0);  // the executor (and the recorder)
    for (std::size_t j = 0; j < obs_readers_.size(); ++j) {
      if (obs_readers_[j]->matched() < 1) return "observations reader " + std::to_string(j) + ": no writer";
      if (command_writers_[j]->matched() < readers)
        return "command writer " + std::to_string(j) + ": " + std::to_string(command_writers_[j]->matched()) +
               " of " + std::to_string(readers) + " readers";
    }
    if (estimate_writer_.matched() < (cfg_.service.recorder ? 1 : 0)) return std::string("estimate writer: no reader");
    transport::PeerSet peers = transport::peers_of(leader_writer_, estimate_writer_);
    for (const auto& w : command_writers_) peers.merge(w->matched_peers());
    if (!heartbeat_.reaches(peers)) return std::string("heartbeat: not every peer's health reader");
    return std::nullopt;
  }, [&] { health(std::min(0.0, clock_.now())); }, cfg_.service.realtime);
  const std::size_t first = runtime::join_step(clock_, sc_.tc);
  first_step_ = first;
  if (first > 0 && first < sc_.steps()) {
    // A restart: the filters know nothing of now. Every follower starts lost
    // (stopped) and is re-initialised from its first frames, its range from
    // the setpoint (the robots were stopped in formation by their watchdogs).
    std::cout << "estimator: joining at t = " << first * sc_.tc << " s; followers re-initialise from fresh frames\n";
    for (std::size_t i = 0; i < standing_.size(); ++i) {
      reinitialise(i, core::State(desired_[i](0), desired_[i](1), 0.0), first);
      standing_[i].set_lost();
    }
    hold_leader_ = true;
    for (std::size_t j = 0; j < expected_inputs_.size(); ++j)
      for (std::size_t m = 0; m < first; ++m) expected_inputs_[j].issue(core::Velocity::Zero());
  }
  for (std::size_t k = first; k < sc_.steps() && !runtime::stop_requested(); ++k) {
    clock_.sleep_until(k * sc_.tc);
    cycle(k);
    if (k == first) {
      // The first cycle can take a while (first writes to newly matched
      // readers): a camera not heard from yet is timed from its end, not the epoch.
      std::lock_guard<std::mutex> lock(mutex_);
      for (double& t : last_frame_) t = std::max(t, clock_.now());
    }
    if (runtime::heartbeat_due(k, sc_.tc)) health(k * sc_.tc);
  }
  const transport::HealthCounters c = health(clock_.now());
  std::uint64_t frames = 0;
  for (const auto& r : obs_readers_) frames += r->received();
  std::uint64_t revised = 0;
  for (const auto& f : bank_) revised += f.stats().revised;
  std::cout << "estimator: " << estimate_writer_.written() << " estimates, " << commands_written()
            << " commands, " << frames << " observation frames, rejected " << c.rejected
            << ", missed deadlines " << c.missed_deadlines << ", frames older than the history " << too_old_
            << " (frames: " << refused_.stale_frames << " not newer than the one held, " << refused_.implausible_frames
            << " implausibly stamped; poses: " << refused_.stale_poses << " not newer, " << refused_.bad_poses
            << " bad), filter steps whose inputs the executors' reports changed " << revised << "\n";
  return 0;
}

}  // namespace formation
