#include "estimator_node.h"

#include <algorithm>
#include <cmath>
#include <spdlog/spdlog.h>

#include "formation/core/angles.h"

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
/// The control step of a sample stamped t [s] (a finite t within the stamp horizon), 0 before the run.
std::size_t step_at(double t, double tc) { return static_cast<std::size_t>(std::max(0L, std::lround(t / tc))); }

loop::LoopConfig loop_config(const scenario::Scenario& sc, const EstimatorConfig& cfg) {
  loop::LoopConfig c = sc.loop_config(cfg.delay_aware, cfg.history);
  c.settle_range_sd = cfg.settle_range_sd;
  c.settle_max = cfg.settle_max;
  c.observable_threshold = cfg.observable_threshold;
  return c;
}
}  // namespace

EstimatorNode::EstimatorNode(const EstimatorConfig& config)
    : cfg_(runtime::validated(config)),
      sc_(scenario::load_scenario(cfg_.service.scenario)),
      clock_(cfg_.service.epoch_ns, cfg_.service.time_scale),
      loop_(loop_config(sc_, cfg_), sc_.initial_estimates(),
            loop::command_lags(transport::participant_config(cfg_.service, "estimator").faults, sc_.follower_count(),
                               sc_.tc, cfg_.delay_aware)),
      in_(sc_.follower_count()),
      pairing_(sc_.follower_count(),
               loop::MeasurementPairing(
                   cfg_.delay_aware ? loop::MeasurementPairing::Rule::kByStep : loop::MeasurementPairing::Rule::kNewest,
                   cfg_.history)),
      liveness_(sc_.follower_count(), sc_.lost_timeout),
      moved_(sc_.follower_count() + 1),
      cam_line_(sc_.follower_count() + 1),
      frames_received_(sc_.follower_count() + 1, -1),
      poses_received_(sc_.follower_count() + 1, -1),
      frames_(runtime::stamp_horizon(sc_.tc)),
      poses_(runtime::stamp_horizon(sc_.tc)),
      command_stamp_(kEstimatorSource, cfg_.service.run_id()),
      leader_stamp_(kEstimatorSource, cfg_.service.run_id()),
      estimate_stamp_(kEstimatorSource, cfg_.service.run_id()),
      participant_(transport::participant_config(cfg_.service, "estimator")),
      leader_writer_(participant_, transport::topics::kLeaderInput, transport::QosKind::kStream,
                     transport::kStreamHistory),
      estimate_writer_(participant_, transport::topics::kEstimate, transport::QosKind::kStream,
                       transport::kStreamHistory),
      heartbeat_(participant_, transport::Role::kEstimator, 0) {
  for (const auto& f : sc_.followers) desired_.push_back(f.desired);
  for (std::uint32_t j = 0; j <= sc_.follower_count(); ++j) {
    // A camera whose frames are delayed on purpose is not waited for.
    wait_for_camera_.push_back(netem::find_fault(participant_.config().faults, "obs", j) == nullptr);
    cam_link_.emplace_back(participant_.config().faults, "obs", j, cfg_.service.inject_seed, cfg_.service.trial);
  }
  // The readers last: their callbacks may run as soon as they exist, on the state above.
  using transport::QosKind;
  for (std::uint32_t j = 0; j <= sc_.follower_count(); ++j) {
    command_writers_.push_back(std::make_unique<transport::Writer<msg::VelocityCommand>>(
        participant_, transport::topics::command(j), QosKind::kStream, transport::kStreamHistory));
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
  if (cfg_.service.lockstep) {
    // Every frame comes (reliable); the camera link's fault is applied here in
    // whole steps, as `formation sim` applies it; cycle k takes what is due.
    if (!std::isfinite(o.capture_time())) return;
    const std::size_t step = step_at(o.capture_time(), sc_.tc);
    frames_received_[o.robot()] = std::max(frames_received_[o.robot()], static_cast<long>(step));
    cam_link_[o.robot()].send(o.capture_time(), StepFrame{step, std::move(fr)}, cam_line_[o.robot()],
                              [this, j = o.robot()](const StepFrame& f, double at) { deliver(j, f, at); });
    frame_arrived_.notify_one();
    return;
  }
  // Whether this camera's frame of the awaited step is in yet (before the offer).
  const bool was_in = frame_in(o.robot(), awaited_);
  if (std::isfinite(o.capture_time()) && std::abs(o.capture_time() - clock_.now()) <= runtime::stamp_horizon(sc_.tc))
    pair_halves(o.robot(), step_at(o.capture_time(), sc_.tc), fr);
  if (const auto r = frames_.offer(o.robot(), std::move(fr), o.capture_time(), clock_.now());
      r != runtime::Offer::kAccepted) {
    if (!cfg_.delay_aware) ++counters_.rejected;  // stale, duplicate, or an implausible capture time
    ++(r == runtime::Offer::kStale ? refused_.stale_frames : refused_.implausible_frames);
    return;
  }
  const double now = clock_.now();
  if (liveness_.frame(o.robot(), now))
    spdlog::info("estimator: camera {} frames again at t = {} s (capture {} s)", o.robot(), now, o.capture_time());
  if (!was_in && frame_in(o.robot(), awaited_) && wait_for_camera_[o.robot()] && awaited_missing_ > 0 &&
      --awaited_missing_ == 0)
    frame_arrived_.notify_one();
}

void EstimatorNode::pair_halves(std::uint32_t camera, std::size_t step, const Frame& fr) {
  // Each half to its follower's pairing, whatever the order of arrival (the pairing's rule decides).
  if (camera == 0) {
    for (std::size_t i = 0; i < pairing_.size(); ++i)
      if (auto l = estimator::leader_half(fr, static_cast<int>(i + 1))) pairing_[i].leader_half(step, l->first, l->second);
  } else if (auto eta = estimator::follower_half(fr)) {
    pairing_[camera - 1].follower_half(step, *eta);
  }
}

void EstimatorNode::deliver(std::uint32_t camera, const StepFrame& f, double at) {
  liveness_.frame(camera, at);
  pair_halves(camera, f.step, f.frame);
}

double EstimatorNode::cycle_now(std::size_t k) const {
  // Lockstep: the cycle's deadline, where `formation sim` takes what has come by.
  return cfg_.service.lockstep ? (k + loop::kFrameWait) * sc_.tc : clock_.now();
}

bool EstimatorNode::await_lockstep(std::unique_lock<std::mutex>& lock, std::size_t k) {
  const auto step = static_cast<long>(k);
  const bool in = clock_.wait_until(frame_arrived_, lock, 0.0, [&] {
    for (std::size_t j = 0; j < frames_received_.size(); ++j)
      if (frames_received_[j] < step || poses_received_[j] < step) return false;
    return true;
  });
  const double due = cycle_now(k);
  for (std::uint32_t j = 0; j < cam_line_.size(); ++j)
    cam_line_[j].pop_due(due, [this, j](const StepFrame& f, double at) { deliver(j, f, at); });
  return in;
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
  const std::size_t step = step_at(p.header().sim_time(), sc_.tc);
  if (cfg_.service.lockstep) {
    poses_received_[p.robot()] = std::max(poses_received_[p.robot()], static_cast<long>(step));
    frame_arrived_.notify_one();
    // An executor down (an executor fault) sends its robot's standing pose for
    // the lockstep to go on, but nothing of it reaches the loop: no liveness,
    // no move (the truth still comes from it, as formation sim has it).
    if (netem::executor_down(participant_.config().faults, p.robot(), step * sc_.tc)) return;
  }
  // Lockstep: heard at its step's time, as formation sim hears it, whenever it arrives.
  liveness_.pose(p.robot(), step, cfg_.service.lockstep ? step * sc_.tc : clock_.now());
  if (cfg_.applied_inputs && p.applied_valid() && step > 0) {
    auto& m = moved_[p.robot()];
    m.push_back({step - 1, core::Velocity(p.applied_v(), p.applied_omega())});
    // Taken out every cycle; bounded for a run whose cycles have not begun.
    if (m.size() > loop_.history()) m.erase(m.begin());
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

bool EstimatorNode::await_frames(std::unique_lock<std::mutex>& lock, double t) {
  awaited_ = t;
  awaited_missing_ = 0;
  for (std::uint32_t j = 0; j <= sc_.follower_count(); ++j) awaited_missing_ += wait_for_camera_[j] && !frame_in(j, t);
  const bool complete =
      clock_.wait_until(frame_arrived_, lock, t + cfg_.frame_wait * sc_.tc, [&] { return awaited_missing_ == 0; });
  awaited_ = std::numeric_limits<double>::quiet_NaN();
  return complete;
}

void EstimatorNode::gather(std::size_t k, double t) {
  auto due = [k](const core::AppliedReport& r) { return r.step >= k; };
  auto take = [&](std::vector<core::AppliedReport>& all, std::vector<core::AppliedReport>& now) {
    const auto end = std::find_if(all.begin(), all.end(), due);
    now.assign(all.begin(), end);
    all.erase(all.begin(), end);
  };
  take(moved_[0], leader_moved_);
  const double now = cycle_now(k), tol = 0.5 * sc_.tc;
  const core::Pose* pl = poses_.at(0, t, tol);
  for (std::size_t i = 0; i < in_.size(); ++i) {
    loop::FollowerInputs& in = in_[i];
    in.measured = pairing_[i].take(k);
    const core::Pose* pf = poses_.at(static_cast<std::uint32_t>(i + 1), t, tol);
    in.truth = pl && pf ? std::optional<core::State>(core::relative_state(*pl, *pf, sc_.d)) : std::nullopt;
    in.desired = desired_[i];
    in.silence = k > first_step_ ? liveness_.of(i + 1, now) : loop::Silence::kNone;
    in.last_pose_step = liveness_.last_pose_step(i + 1);
    take(moved_[i + 1], in.moved);
  }
}

void EstimatorNode::publish_command(std::size_t robot, const core::Velocity& u, double t) {
  msg::VelocityCommand c;
  c.robot(static_cast<std::uint32_t>(robot));
  command_stamp_(c.header(), t);
  c.v(u(0));
  c.omega(u(1));
  command_writers_[robot]->write(c);
}

void EstimatorNode::publish_estimate(std::size_t follower, const loop::FollowerStep& s, const core::Velocity& ul,
                                     double t) {
  msg::FollowerEstimate e;
  e.follower(static_cast<std::uint32_t>(follower));
  estimate_stamp_(e.header(), t);
  e.rho(s.estimate(0));
  e.psi(s.estimate(1));
  e.beta(s.estimate(2));
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) e.covariance()[3 * r + c] = s.covariance(r, c);
  e.eoj_sigma_min(s.sigma_min);
  e.det_j(s.det_j);
  e.lost(s.lost);
  e.observable(s.observable);
  e.measured(s.measured);
  e.nees_valid(s.nees.has_value());
  e.nees(s.nees.value_or(0.0));
  e.rho_des(in_[follower - 1].desired(0));
  e.psi_des(in_[follower - 1].desired(1));
  e.leader_omega(ul(1));
  e.marker_offset(sc_.d);
  estimate_writer_.write(e);
}

void EstimatorNode::report(const std::vector<loop::LoopEvent>& events) {
  using Kind = loop::LoopEvent::Kind;
  std::uint64_t safety = 0;
  for (const auto& e : events) {
    const double t = e.step * sc_.tc;
    const std::string truth = e.true_range ? ", true " + std::to_string(*e.true_range) + " m" : std::string();
    switch (e.kind) {
      case Kind::kLost:
        ++safety;
        spdlog::warn("estimator: follower {} lost at t = {} s ({}): stopping it{}", e.follower, t, loop::to_string(e.why),
                     e.repredicted_from ? "; its filter re-predicted from t = " + std::to_string(*e.repredicted_from * sc_.tc) +
                                              " s with the robot stopped" +
                                              (e.whole ? "" : " (from the oldest step held: the history is shorter)")
                                        : std::string());
        break;
      case Kind::kBack:
        ++safety;
        spdlog::info("estimator: follower {} back at t = {} s: filter re-initialised (range kept at {} m{})", e.follower,
                     t, e.range, truth);
        break;
      case Kind::kSettled:
      case Kind::kSettleTimedOut:
        spdlog::info("estimator: follower {} range {} at t = {} s (sd {} m of {} m{}): the controller takes it",
                     e.follower, e.kind == Kind::kSettled ? "settled" : "not settled", t, e.range_sd, e.range, truth);
        break;
      case Kind::kCovarianceReset:
        ++safety;
        spdlog::warn("estimator: follower {} covariance not positive definite at t = {} s: filter reset", e.follower, t);
        break;
      case Kind::kLeaderResumes:
        spdlog::info("estimator: every follower tracked at t = {} s: the leader goes on", t);
        break;
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  counters_.safety_events += safety;
}

void EstimatorNode::cycle(std::size_t k) {
  const double t = k * sc_.tc;
  events_.clear();
  const core::Velocity ul = loop_.leader_command(k, sc_.leader_input(k), events_);
  auto publish_leader = [&] {
    publish_command(0, ul, t);
    msg::LeaderInput li;
    leader_stamp_(li.header(), t);
    li.v(ul(0));
    li.omega(ul(1));
    leader_writer_.write(li);
  };
  // Real time: the leader's command first, so it moves on time whatever the
  // frames do. Lockstep: after the frames, or the leader would run a step
  // ahead and its camera draw frame k from pose k + 1.
  if (!cfg_.service.lockstep) publish_leader();
  {
    std::unique_lock<std::mutex> lock(mutex_);
    counters_.missed_deadlines += !(cfg_.service.lockstep ? await_lockstep(lock, k) : await_frames(lock, t));
    gather(k, t);
  }
  if (cfg_.service.lockstep) publish_leader();
  const std::uint64_t too_old = loop_.too_old();
  loop_.step(k, ul, leader_moved_, in_, out_, events_);
  for (std::size_t i = 0; i < out_.size(); ++i) {
    publish_command(i + 1, out_[i].command, t);
    publish_estimate(i + 1, out_[i], ul, t);
  }
  report(events_);
  std::lock_guard<std::mutex> lock(mutex_);
  counters_.rejected += loop_.too_old() - too_old;  // older than the history reaches
  if (!cfg_.service.lockstep && clock_.now() > t + sc_.tc)
    ++counters_.missed_deadlines;  // commands out after the period they are for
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
    // Every executor (and the recorder) reads this health topic: it is how an
    // executor knows its command source, so it must before the first command.
    const int health_readers = static_cast<int>(command_writers_.size()) + (cfg_.service.recorder ? 1 : 0);
    if (heartbeat_.health_readers() < health_readers)
      return "health writer: " + std::to_string(heartbeat_.health_readers()) + " of " +
             std::to_string(health_readers) + " readers (the executors take commands only from its participant)";
    transport::PeerSet peers = transport::peers_of(leader_writer_, estimate_writer_);
    for (const auto& w : command_writers_) peers.merge(w->matched_peers());
    if (!heartbeat_.reaches(peers)) return std::string("heartbeat: not every peer's health reader");
    return std::nullopt;
  }, [&] { health(std::min(0.0, clock_.now())); }, cfg_.service.realtime);
  if (cfg_.service.lockstep) clock_.enter_lockstep();
  const std::size_t first = runtime::join_step(clock_, sc_.tc);
  first_step_ = first;
  if (first > 0 && first < sc_.steps()) {
    // A restart: the filters know nothing of now. Every follower starts lost
    // (stopped) and is re-initialised from its first frames, its range from
    // the setpoint (the robots were stopped in formation by their watchdogs).
    spdlog::info("estimator: joining at t = {} s; followers re-initialise from fresh frames", first * sc_.tc);
    std::lock_guard<std::mutex> lock(mutex_);
    loop_.join(first, desired_);
  }
  for (std::size_t k = first; k < sc_.steps() && !runtime::stop_requested(); ++k) {
    clock_.sleep_until(k * sc_.tc);
    cycle(k);
    if (k == first) {
      // The first cycle can take a while (first writes to newly matched
      // readers): a camera not heard from yet is timed from its end, not the epoch.
      std::lock_guard<std::mutex> lock(mutex_);
      liveness_.started(cycle_now(k));
    }
    if (runtime::heartbeat_due(k, sc_.tc)) health(k * sc_.tc);
  }
  const transport::HealthCounters c = health(clock_.now());
  std::uint64_t frames = 0;
  for (const auto& r : obs_readers_) frames += r->received();
  std::uint64_t revised = 0, unpaired = 0;
  for (std::size_t i = 0; i < loop_.followers(); ++i) revised += loop_.filter(i).stats().revised;
  for (const auto& p : pairing_) unpaired += p.unpaired();
  spdlog::info(
      "estimator: {} estimates, {} commands, {} observation frames, rejected {}, missed deadlines {}, frames older than "
      "the history {}, halves without their partner {} (frames: {} not newer than the one held, {} implausibly "
      "stamped; poses: {} not newer, {} bad), filter steps whose inputs the executors' reports changed {}",
      estimate_writer_.written(), commands_written(), frames, c.rejected, c.missed_deadlines, loop_.too_old(), unpaired,
      refused_.stale_frames, refused_.implausible_frames, refused_.stale_poses, refused_.bad_poses, revised);
  return 0;
}

}  // namespace formation
