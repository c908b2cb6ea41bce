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

scenario::Scenario load(const EstimatorConfig& cfg) {
  scenario::Scenario sc = scenario::load_scenario(cfg.service.scenario, cfg.service.architecture);
  if (cfg.follower > sc.follower_count())
    throw std::invalid_argument("--follower must be in [1, " + std::to_string(sc.follower_count()) + "] (got " +
                                std::to_string(cfg.follower) + ")");
  if (cfg.follower > 0 && sc.architecture != loop::Architecture::kDecentralized)
    throw std::invalid_argument("--follower " + std::to_string(cfg.follower) + ": " + sc.source +
                                " is centralized (the leader's estimator runs every follower's loop); "
                                "--architecture decentralized to run it on its follower's host");
  return sc;
}

/// The followers whose loops run in this process: every one centralized,
/// decentralized the one of its host (none on the leader's).
std::vector<std::uint32_t> own_followers(const scenario::Scenario& sc, std::size_t follower) {
  std::vector<std::uint32_t> f;
  if (sc.architecture == loop::Architecture::kDecentralized) {
    if (follower > 0) f.push_back(static_cast<std::uint32_t>(follower));
  } else {
    for (std::uint32_t j = 1; j <= sc.follower_count(); ++j) f.push_back(j);
  }
  return f;
}

std::vector<core::State> initial_of(const scenario::Scenario& sc, const std::vector<std::uint32_t>& followers) {
  const std::vector<core::State> all = sc.initial_estimates();
  std::vector<core::State> v;
  for (const auto f : followers) v.push_back(all[f - 1]);
  return v;
}

std::vector<std::size_t> lags_of(const scenario::Scenario& sc, const EstimatorConfig& cfg, std::size_t followers) {
  return loop::command_lags(sc.architecture, transport::participant_config(cfg.service, "estimator").faults, followers,
                            sc.tc, cfg.delay_aware);
}
}  // namespace

EstimatorNode::EstimatorNode(const EstimatorConfig& config, std::shared_ptr<transport::Participant> shared,
                             bool listen)
    : cfg_(runtime::validated(config)),
      sc_(load(cfg_)),
      decentralized_(sc_.architecture == loop::Architecture::kDecentralized),
      node_robot_(static_cast<std::uint32_t>(cfg_.follower)),
      followers_(own_followers(sc_, cfg_.follower)),
      plays_leader_(cfg_.follower == 0),
      clock_(cfg_.service.epoch_ns, cfg_.service.time_scale),
      loop_(loop_config(sc_, cfg_), initial_of(sc_, followers_), lags_of(sc_, cfg_, followers_.size())),
      in_(followers_.size()),
      pairing_(followers_.size(), loop::estimator_pairing(cfg_.delay_aware, cfg_.history)),
      liveness_(sc_.follower_count(), sc_.lost_timeout),
      moved_(sc_.follower_count() + 1),
      cam_line_(sc_.follower_count() + 1),
      frames_received_(sc_.follower_count() + 1, -1),
      poses_received_(sc_.follower_count() + 1, -1),
      frames_(runtime::stamp_horizon(sc_.tc)),
      poses_(runtime::stamp_horizon(sc_.tc)),
      command_stamp_(node_robot_, cfg_.service.run_id()),
      leader_stamp_(node_robot_, cfg_.service.run_id()),
      estimate_stamp_(node_robot_, cfg_.service.run_id()),
      participant_(shared ? shared
                          : std::make_shared<transport::Participant>(transport::participant_config(
                                cfg_.service, runtime::node_name(transport::node_id(transport::Role::kEstimator, node_robot_)),
                                node_robot_))),
      heartbeat_(*participant_, transport::Role::kEstimator, node_robot_, listen) {
  using transport::QosKind;
  // The leader's host, decentralized, runs no filter: it reads no frame or pose
  // but in lockstep, where camera 0's frame and executor 0's pose of step k pace it.
  if (!(decentralized_ && followers_.empty() && !cfg_.service.lockstep)) robots_.push_back(0);
  robots_.insert(robots_.end(), followers_.begin(), followers_.end());
  for (const auto& f : sc_.followers) desired_.push_back(f.desired);
  const auto& faults = participant_->config().faults;
  for (std::uint32_t j = 0; j <= sc_.follower_count(); ++j) {
    // A camera whose frames are delayed on purpose is not waited for; nor one this process does not read.
    const bool read = std::find(robots_.begin(), robots_.end(), j) != robots_.end();
    wait_for_camera_.push_back(read && netem::find_fault(faults, "obs", j) == nullptr);
    // Decentralized, a follower's host has its own instance of the leader camera's link, as formation sim.
    cam_link_.push_back(
        decentralized_ && j == 0 && node_robot_ > 0
            ? loop::Link::received_by(faults, "obs", 0, node_robot_, cfg_.service.inject_seed, cfg_.service.trial)
            : loop::Link(faults, "obs", j, cfg_.service.inject_seed, cfg_.service.trial));
  }
  if (decentralized_ && node_robot_ > 0) {
    input_link_ = loop::Link(faults, "leader_input", node_robot_, cfg_.service.inject_seed, cfg_.service.trial);
    // u_L or the leader camera silent: the follower is held (leader_input_timeout, leader_camera_timeout, if
    // given), lost (lost_timeout, as for any silent camera).
    liveness_.watch_leader_input(sc_.holds());
  }
  if (plays_leader_)
    leader_writer_ = std::make_unique<transport::Writer<msg::LeaderInput>>(
        *participant_, transport::topics::kLeaderInput, QosKind::kStream, transport::kStreamHistory);
  if (!followers_.empty())
    estimate_writer_ = std::make_unique<transport::Writer<msg::FollowerEstimate>>(
        *participant_, transport::topics::kEstimate, QosKind::kStream, transport::kStreamHistory);
  command_writers_.resize(sc_.follower_count() + 1);
  if (plays_leader_)
    command_writers_[0] = std::make_unique<transport::Writer<msg::VelocityCommand>>(
        *participant_, transport::topics::command(0), QosKind::kStream, transport::kStreamHistory);
  for (const auto f : followers_)
    command_writers_[f] = std::make_unique<transport::Writer<msg::VelocityCommand>>(
        *participant_, transport::topics::command(f), QosKind::kStream, transport::kStreamHistory);
  // The readers last: their callbacks may run as soon as they exist, on the state above.
  for (const std::uint32_t j : robots_) {
    obs_readers_.push_back(std::make_unique<transport::Reader<msg::Observations>>(
        *participant_, transport::topics::observations(j), QosKind::kStream,
        [this, j](const msg::Observations& o) { on_observations(o, j); }, 8));
    pose_readers_.push_back(std::make_unique<transport::Reader<msg::RobotPose>>(
        *participant_, transport::topics::pose(j), QosKind::kStream, [this, j](const msg::RobotPose& p) { on_pose(p, j); },
        8));
  }
  if (decentralized_ && node_robot_ > 0)
    input_reader_ = std::make_unique<transport::Reader<msg::LeaderInput>>(
        *participant_, transport::topics::kLeaderInput, QosKind::kStream,
        [this](const msg::LeaderInput& li) { on_leader_input(li); }, 8);
  if (decentralized_ && node_robot_ == 0 && sc_.active_sensing.enabled()) {
    // The leader's host flies active sensing from the estimates the followers' hosts publish.
    host_active_.emplace(sc_.active_sensing, sc_.tc, sc_.controller_config(), sc_.leader_initial_pose);
    remote_.emplace(sc_.ekf_params(), sc_.follower_count(), sc_.lost_timeout);
  }
  if (decentralized_ && node_robot_ == 0 && (cfg_.service.lockstep || remote_)) {
    estimates_received_.assign(sc_.follower_count() + 1, -1);
    estimate_reader_ = std::make_unique<transport::Reader<msg::FollowerEstimate>>(
        *participant_, transport::topics::kEstimate, QosKind::kStream,
        [this](const msg::FollowerEstimate& e) {
          std::lock_guard<std::mutex> lock(mutex_);
          const double t = e.header().sim_time();
          // Its own host's estimate of a follower (decentralized, stamped with the follower's robot).
          if (e.follower() < 1 || e.follower() > sc_.follower_count() || e.header().source() != e.follower() ||
              !std::isfinite(t))
            return;
          const std::size_t step = step_at(t, sc_.tc);
          // Lockstep: its host has done the step, whatever the values.
          estimates_received_[e.follower()] = std::max(estimates_received_[e.follower()], static_cast<long>(step));
          frame_arrived_.notify_one();
          if (!remote_) return;
          const core::State s(e.rho(), e.psi(), e.beta());
          const Eigen::Matrix3d p =
              Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(e.covariance().data());
          if (!(s.allFinite() && p.allFinite() && e.rho() > 0 && std::isfinite(e.rho_des()) &&
                std::isfinite(e.psi_des()))) {
            ++counters_.rejected;  // no filter's: active sensing does not plan from it
            return;
          }
          remote_->heard(e.follower() - 1, step, s, p, core::Setpoint(e.rho_des(), e.psi_des()), e.driven());
        },
        8);
  }
  if (!followers_.empty())
    setpoint_reader_ = std::make_unique<transport::Reader<msg::FormationSetpoint>>(
        *participant_, transport::topics::kSetpoint, QosKind::kState,
        [this](const msg::FormationSetpoint& s) { on_setpoint(s); }, 8);
  if (decentralized_)
    spdlog::info("estimator{}: decentralized, {}", node_robot_ == 0 ? "" : std::to_string(node_robot_),
                 node_robot_ == 0 ? "the leader's host: the plan to its executor and on leader_input"
                                  : "follower " + std::to_string(node_robot_) + "'s loop on its own host");
}

std::size_t EstimatorNode::index_of(std::uint32_t f) const {
  return static_cast<std::size_t>(std::find(followers_.begin(), followers_.end(), f) - followers_.begin());
}

void EstimatorNode::on_leader_input(const msg::LeaderInput& li) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++counters_.received;
  const double t = li.header().sim_time();
  const core::Velocity u(li.v(), li.omega());
  if (li.header().source() != 0 || !std::isfinite(t) || !core::is_plausible(u, sc_.v_max, sc_.omega_max) ||
      std::abs(t - clock_.now()) > runtime::stamp_horizon(sc_.tc)) {
    ++counters_.rejected;  // not the leader's host's, or not a velocity the leader can have
    return;
  }
  const bool was_in = input_in(awaited_);
  const InputSample sample{step_at(t, sc_.tc), u};
  if (cfg_.service.lockstep) {
    // As a frame: the link's fault in whole steps, taken by the cycle it is due at.
    inputs_received_ = std::max(inputs_received_, static_cast<long>(sample.step));
    input_link_.send(t, sample, input_line_, [this](const InputSample& s, double at) { take_input(s, at); });
    frame_arrived_.notify_one();
    return;
  }
  take_input(sample, clock_.now());
  if (!was_in && input_in(awaited_) && awaited_input_ && awaited_missing_ > 0 && --awaited_missing_ == 0)
    frame_arrived_.notify_one();
}

void EstimatorNode::take_input(const InputSample& s, double at) {
  liveness_.leader_input(at);
  if (!input_known_ || s.step > input_known_->step) input_known_ = s;
}

bool EstimatorNode::input_in(double t) const {
  if (!input_reader_) return true;
  return input_known_ && std::isfinite(t) && input_known_->step >= step_at(t, sc_.tc);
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
      if (auto l = estimator::leader_half(fr, static_cast<int>(followers_[i])))
        pairing_[i].leader_half(step, l->first, l->second);
  } else if (const std::size_t i = index_of(camera); i < pairing_.size()) {
    if (auto eta = estimator::follower_half(fr)) pairing_[i].follower_half(step, *eta);
  }
}

void EstimatorNode::deliver(std::uint32_t camera, const StepFrame& f, double at) {
  liveness_.frame(camera, at);
  pair_halves(camera, f.step, f.frame);
}

double EstimatorNode::cycle_now(std::size_t k) const {
  // Lockstep: the cycle's deadline, where `formation sim` takes what has come by.
  return cfg_.service.lockstep ? loop::step_deadline(k, sc_.tc) : clock_.now();
}

bool EstimatorNode::await_lockstep(std::unique_lock<std::mutex>& lock, std::size_t k) {
  const auto step = static_cast<long>(k);
  const bool in = clock_.wait_until(frame_arrived_, lock, 0.0, [&] {
    for (const std::uint32_t j : robots_)
      if (frames_received_[j] < step || poses_received_[j] < step) return false;
    return !input_reader_ || inputs_received_ >= step;
  });
  const double due = cycle_now(k);
  for (const std::uint32_t j : robots_)
    cam_line_[j].pop_due(due, [this, j](const StepFrame& f, double at) { deliver(j, f, at); });
  input_line_.pop_due(due, [this](const InputSample& s, double at) { take_input(s, at); });
  return in;
}

bool EstimatorNode::frame_in(std::uint32_t camera, double t) const {
  const auto* e = frames_.find(camera);
  return e && loop::fresh_at(e->time, t, sc_.tc);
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
    if (netem::executor_down(participant_->config().faults, p.robot(), step * sc_.tc)) return;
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
  // A follower's host waits for u_L of the step as for a frame (formation sim has it by the cycle's deadline).
  awaited_input_ =
      input_reader_ && netem::find_fault(participant_->config().faults, "leader_input", node_robot_) == nullptr;
  awaited_missing_ += awaited_input_ && !input_in(t);
  const bool complete =
      clock_.wait_until(frame_arrived_, lock, t + cfg_.frame_wait * sc_.tc, [&] { return awaited_missing_ == 0; });
  awaited_ = std::numeric_limits<double>::quiet_NaN();
  awaited_input_ = false;
  return complete;
}

void EstimatorNode::gather(std::size_t k, double t) {
  auto due = [k](const core::AppliedReport& r) { return r.step >= k; };
  auto take = [&](std::vector<core::AppliedReport>& all, std::vector<core::AppliedReport>& now) {
    const auto end = std::find_if(all.begin(), all.end(), due);
    now.assign(all.begin(), end);
    all.erase(all.begin(), end);
  };
  take(moved_[0], leader_motion_.moved);
  const double now = cycle_now(k), tol = 0.5 * sc_.tc;
  leader_motion_.stood_from = k > first_step_ ? liveness_.stood_from(0, now) : std::nullopt;
  const core::Pose* pl = poses_.at(0, t, tol);
  for (std::size_t i = 0; i < in_.size(); ++i) {
    const std::uint32_t f = followers_[i];
    loop::FollowerInputs& in = in_[i];
    in.measured = pairing_[i].take(k);
    const core::Pose* pf = poses_.at(f, t, tol);
    in.truth = pl && pf ? std::optional<core::State>(core::relative_state(*pl, *pf, sc_.d)) : std::nullopt;
    in.desired = desired_[f - 1];
    in.silence = k > first_step_ ? liveness_.of(f, now) : loop::Silence::kNone;
    in.held = k > first_step_ ? liveness_.held_by(now) : loop::Silence::kNone;
    in.last_pose_step = liveness_.last_pose_step(f);
    take(moved_[f], in.moved);
  }
}

void EstimatorNode::publish_command(std::size_t robot, const core::Velocity& u, double t) {
  msg::VelocityCommand c;
  c.robot(static_cast<std::uint32_t>(robot));
  command_stamp_(c.header(), t);
  c.v(u(0));
  c.omega(u(1));
  command_writers_[robot]->write(c);  // one of this process's robots (cycle)
}

void EstimatorNode::publish_estimate(std::size_t i, const loop::FollowerStep& s, const core::Velocity& ul, double t) {
  msg::FollowerEstimate e;
  e.follower(followers_[i]);
  estimate_stamp_(e.header(), t);
  e.rho(s.estimate(0));
  e.psi(s.estimate(1));
  e.beta(s.estimate(2));
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) e.covariance()[3 * r + c] = s.covariance(r, c);
  e.eoj_sigma_min(s.sigma_min);
  e.det_j(s.det_j);
  e.lost(s.lost);
  e.driven(s.driven);
  e.held(s.held);
  e.observable(s.observable);
  e.measured(s.measured);
  e.nees_valid(s.nees.has_value());
  e.nees(s.nees.value_or(0.0));
  e.rho_des(in_[i].desired(0));
  e.psi_des(in_[i].desired(1));
  e.leader_omega(ul(1));
  e.marker_offset(sc_.d);
  estimate_writer_->write(e);
}

void EstimatorNode::report(const std::vector<loop::LoopEvent>& events) {
  using Kind = loop::LoopEvent::Kind;
  std::uint64_t safety = 0;
  for (loop::LoopEvent e : events) {
    if (e.follower != 0) e.follower = followers_[e.follower - 1];  // the loop's index to the scenario's follower
    const double t = e.step * sc_.tc;
    const std::string truth = e.true_range ? ", true " + std::to_string(*e.true_range) + " m" : std::string();
    switch (e.kind) {
      case Kind::kLost:
        ++safety;
        spdlog::warn(
            "estimator: follower {} lost at t = {} s ({}): stopping it{}", e.follower, t, loop::to_string(e.why),
            e.repredicted_from ? "; its filter re-predicted from t = " + std::to_string(*e.repredicted_from * sc_.tc) +
                                     (e.why == loop::Silence::kLeaderExecutor ? " s with the leader stopped"
                                                                              : " s with the robot stopped") +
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
      case Kind::kHeld:
        ++safety;
        spdlog::warn("estimator: follower {} held at t = {} s ({} for over {} s): stopping it until heard again",
                     e.follower, t, loop::to_string(e.why), sc_.holds().of(e.why).value_or(0.0));
        break;
      case Kind::kResumed:
        spdlog::info("estimator: follower {} resumes at t = {} s (held for: {}; heard again)", e.follower, t,
                     loop::to_string(e.why));
        break;
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  counters_.safety_events += safety;
}

void EstimatorNode::cycle(std::size_t k) {
  const double t = k * sc_.tc;
  events_.clear();
  // The leader's input: centralized the loop's (held while a follower is lost,
  // with active sensing's excitation); decentralized the leader's host plays
  // the plan, and a follower's host takes the newest it has (below).
  core::Velocity ul = core::Velocity::Zero();
  if (plays_leader_) {
    // Under the lock when the outlook is read: it points into the estimates as the reader keeps them.
    std::unique_lock<std::mutex> lock(mutex_, std::defer_lock);
    if (decentralized_ && host_active_) lock.lock();
    ul = loop::leader_input(k, sc_.leader_input(k), !decentralized_ ? &loop_ : nullptr,
                            decentralized_ && host_active_ ? &*host_active_ : nullptr, remote_ ? &*remote_ : nullptr,
                            events_);
  }
  auto publish_input = [&] {
    msg::LeaderInput li;
    leader_stamp_(li.header(), t);
    const loop::LeaderStepInfo s =
        !decentralized_ ? loop_.leader_step(ul) : loop::leader_step_info(host_active_ ? &*host_active_ : nullptr, ul);
    li.v(ul(0));
    li.omega(ul(1));
    li.active(s.active);
    li.excitation_on(s.excitation_on);
    li.planned_omega(s.planned_omega);
    li.planned_x(s.planned_pose.x);
    li.planned_y(s.planned_pose.y);
    li.planned_theta(s.planned_pose.theta);
    li.cross_track(s.cross_track);
    leader_writer_->write(li);
  };
  // Real time: the leader's command first, so it moves on time whatever the
  // frames do. Lockstep: after the frames, or the leader would run a step
  // ahead and its camera draw frame k from pose k + 1.
  if (plays_leader_ && !cfg_.service.lockstep) {
    publish_command(0, ul, t);
    publish_input();
  }
  {
    std::unique_lock<std::mutex> lock(mutex_);
    if (cfg_.service.lockstep)
      counters_.missed_deadlines += !await_lockstep(lock, k);
    else if (!followers_.empty())
      counters_.missed_deadlines += !await_frames(lock, t);
    gather(k, t);
    if (!plays_leader_) ul = input_known_ ? input_known_->u : core::Velocity::Zero();
  }
  if (plays_leader_ && cfg_.service.lockstep) {
    if (estimate_reader_) {
      // Decentralized: u_L of step k to the followers' hosts, and the leader's
      // command once every follower's loop has done step k.
      publish_input();
      std::unique_lock<std::mutex> lock(mutex_);
      clock_.wait_until(frame_arrived_, lock, 0.0, [&] {
        return std::all_of(estimates_received_.begin() + 1, estimates_received_.end(),
                           [&](long s) { return s >= static_cast<long>(k); });
      });
      lock.unlock();
      publish_command(0, ul, t);
    } else {
      publish_command(0, ul, t);
      publish_input();
    }
  }
  if (followers_.empty()) return;  // the leader's host, decentralized: no filter
  // A follower's host keeps the loop's book of the leader's input as formation sim does.
  if (!plays_leader_) loop_.leader_command(k, ul, events_);
  const std::uint64_t too_old = loop_.too_old();
  loop_.step(k, ul, leader_motion_, in_, out_, events_);
  for (std::size_t i = 0; i < out_.size(); ++i) {
    publish_command(followers_[i], out_[i].command, t);
    publish_estimate(i, out_[i], ul, t);
  }
  report(events_);
  std::lock_guard<std::mutex> lock(mutex_);
  counters_.rejected += loop_.too_old() - too_old;  // older than the history reaches
  if (!cfg_.service.lockstep && clock_.now() > t + sc_.tc)
    ++counters_.missed_deadlines;  // commands out after the period they are for
}

std::uint64_t EstimatorNode::commands_written() const {
  std::uint64_t n = 0;
  for (const auto& w : command_writers_) n += w ? w->written() : 0;
  return n;
}

int EstimatorNode::run() {
  auto health = [&](double t) {
    transport::HealthCounters c;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      c = counters_;
    }
    c.published = commands_written() + (leader_writer_ ? leader_writer_->written() : 0) +
                  (estimate_writer_ ? estimate_writer_->written() : 0);
    heartbeat_.publish(t, c);
    return c;
  };
  // The first heartbeat, before the run, opens the transport to every peer (a
  // shared-memory port's first message blocks about 1/3 s: Heartbeat); it
  // must not fall on the first control cycle.
  const std::string name = runtime::node_name(transport::node_id(transport::Role::kEstimator, node_robot_));
  runtime::await_discovery(
      name, clock_, cfg_.service.start_dir,
      [&]() -> std::optional<std::string> {
        const int recorder = cfg_.service.recorder ? 1 : 0;
        const int readers = 1 + recorder;  // the executor (and the recorder)
        for (std::size_t r = 0; r < obs_readers_.size(); ++r)
          if (obs_readers_[r]->matched() < 1)
            return "observations reader " + std::to_string(robots_[r]) + ": no writer";
        int executors = 0;
        for (std::size_t j = 0; j < command_writers_.size(); ++j) {
          if (!command_writers_[j]) continue;
          ++executors;
          if (command_writers_[j]->matched() < readers)
            return "command writer " + std::to_string(j) + ": " + std::to_string(command_writers_[j]->matched()) +
                   " of " + std::to_string(readers) + " readers";
        }
        if (estimate_writer_ && estimate_writer_->matched() < recorder)
          return std::string("estimate writer: no reader");
        // Decentralized, every follower's host reads u_L from the leader's.
        const int input_readers = (decentralized_ ? static_cast<int>(sc_.follower_count()) : 0) + recorder;
        if (leader_writer_ && leader_writer_->matched() < input_readers)
          return "leader input writer: " + std::to_string(leader_writer_->matched()) + " of " +
                 std::to_string(input_readers) + " readers";
        if (input_reader_ && input_reader_->matched() < 1)
          return std::string("leader input reader: no writer (the leader's host's estimator)");
        // Every executor it commands (and the recorder) reads this health topic: it
        // is how an executor knows its command source, so it must before the first command.
        const int health_readers = executors + recorder;
        if (heartbeat_.health_readers() < health_readers)
          return "health writer: " + std::to_string(heartbeat_.health_readers()) + " of " +
                 std::to_string(health_readers) + " readers (the executors take commands only from its participant)";
        transport::PeerSet peers;
        if (leader_writer_) peers.merge(leader_writer_->matched_peers());
        if (estimate_writer_) peers.merge(estimate_writer_->matched_peers());
        for (const auto& w : command_writers_)
          if (w) peers.merge(w->matched_peers());
        if (!heartbeat_.reaches(peers)) return std::string("heartbeat: not every peer's health reader");
        return std::nullopt;
      },
      [&] { health(std::min(0.0, clock_.now())); }, cfg_.service.realtime);
  if (cfg_.service.lockstep) clock_.enter_lockstep();
  const std::size_t first = runtime::join_step(clock_, sc_.tc);
  first_step_ = first;
  if (first > 0 && first < sc_.steps()) {
    // A restart: the filters know nothing of now. Every follower starts lost
    // (stopped) and is re-initialised from its first frames, its range from
    // the setpoint (the robots were stopped in formation by their watchdogs).
    spdlog::info("estimator: joining at t = {} s; followers re-initialise from fresh frames", first * sc_.tc);
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<core::Setpoint> desired;
    for (const auto f : followers_) desired.push_back(desired_[f - 1]);
    loop_.join(first, desired);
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
      "estimator: {} estimates, {} commands, {} observation frames, rejected {}, missed deadlines {}, frames older "
      "than the history {}, halves without their partner {} (frames: {} not newer than the one held, {} implausibly "
      "stamped; poses: {} not newer, {} bad), filter steps whose inputs the executors' reports changed {}",
      estimate_writer_ ? estimate_writer_->written() : 0, commands_written(), frames, c.rejected, c.missed_deadlines,
      loop_.too_old(), unpaired, refused_.stale_frames, refused_.implausible_frames, refused_.stale_poses,
      refused_.bad_poses, revised);
  return 0;
}

}  // namespace formation
