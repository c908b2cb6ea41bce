#include "estimator_node.h"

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
  if (!(observable_threshold >= 0.0))
    return "--observable-threshold must be >= 0 (got " + std::to_string(observable_threshold) + ")";
  return std::nullopt;
}

namespace {
const EstimatorConfig& checked(const EstimatorConfig& c) {
  if (auto e = c.validate()) throw std::invalid_argument(*e);
  return c;
}
constexpr std::uint32_t kEstimatorSource = 0;
constexpr double kMaxSetpointRange = 1000.0;  ///< [m]: beyond any camera's reach
}  // namespace

EstimatorNode::EstimatorNode(const EstimatorConfig& config)
    : cfg_(checked(config)),
      sc_(scenario::load_scenario(cfg_.service.scenario)),
      clock_(cfg_.service.epoch_ns, cfg_.service.time_scale),
      ctrl_(sc_.controller_config()),
      frames_(100 * sc_.tc + 1.0),
      poses_(100 * sc_.tc + 1.0),
      command_stamp_(kEstimatorSource),
      leader_stamp_(kEstimatorSource),
      estimate_stamp_(kEstimatorSource),
      participant_(transport::participant_config(cfg_.service, "estimator")),
      leader_writer_(participant_, transport::topics::kLeaderInput, transport::QosKind::kStream, 256),
      estimate_writer_(participant_, transport::topics::kEstimate, transport::QosKind::kStream, 256),
      heartbeat_(participant_, transport::Role::kEstimator, 0),
      setpoint_reader_(participant_, transport::topics::kSetpoint, transport::QosKind::kState,
                       [this](const msg::FormationSetpoint& s) { on_setpoint(s); }, 8) {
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
  for (const auto& f : sc_.followers) {
    filters_.emplace_back(sc_.ekf_params(), f.initial_estimate, sc_.p0());
    desired_.push_back(f.desired);
  }
}

void EstimatorNode::on_observations(const msg::Observations& o, std::uint32_t topic_robot) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++counters_.received;
  if (o.robot() != topic_robot || o.header().source() != o.robot()) {
    ++counters_.rejected;
    return;
  }
  Frame fr;
  for (const auto& a : o.angles()) {
    if (!a.seen()) continue;  // not seen: no angle; the filter will predict only
    if (!std::isfinite(a.angle()) || std::abs(a.angle()) > core::kPi + 1e-9) {
      ++counters_.rejected;  // non-finite or out of range: not a view-angle
      continue;
    }
    fr[a.target()] = a.angle();
  }
  if (frames_.offer(o.robot(), std::move(fr), o.capture_time(), clock_.now()) != runtime::Offer::kAccepted) {
    ++counters_.rejected;  // stale, duplicate, or an implausible capture time
    return;
  }
  frame_arrived_.notify_one();
}

void EstimatorNode::on_pose(const msg::RobotPose& p, std::uint32_t topic_robot) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++counters_.received;
  if (!core::is_plausible({p.x(), p.y(), p.theta()}) || p.robot() != topic_robot ||
      p.header().source() != p.robot() ||
      poses_.offer(p.robot(), core::Pose{p.x(), p.y(), p.theta()}, p.header().sim_time(), clock_.now()) !=
          runtime::Offer::kAccepted)
    ++counters_.rejected;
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

EstimatorNode::CycleInputs EstimatorNode::inputs(std::size_t robot, double t) const {
  const double tol = 0.5 * sc_.tc;
  CycleInputs in;
  const Frame* leader = frames_.at(0, t, tol);
  const Frame* follower = frames_.at(static_cast<std::uint32_t>(robot), t, tol);
  if (leader && follower) {
    auto xi = leader->find(core::body_id(static_cast<int>(robot))), psi = leader->find(core::marker_id(static_cast<int>(robot)));
    auto eta = follower->find(core::body_id(0));
    if (xi != leader->end() && psi != leader->end() && eta != follower->end())
      in.y = core::Output(psi->second, core::wrap_angle(-xi->second + eta->second + core::kPi));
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
  const core::Velocity ul = sc_.leader_input(k);
  publish_command(0, ul, t);
  msg::LeaderInput li;
  leader_stamp_(li.header(), t);
  li.v(ul(0));
  li.omega(ul(1));
  leader_writer_.write(li);

  std::vector<CycleInputs> in(q);
  std::vector<core::Setpoint> desired;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    const bool complete = clock_.wait_until(frame_arrived_, lock, t + cfg_.frame_wait * tc, [&] {
      return frames_.all_since(0, static_cast<std::uint32_t>(q), t - 0.25 * tc);
    });
    counters_.missed_deadlines += !complete;
    for (std::size_t i = 0; i < q; ++i) in[i] = inputs(i + 1, t);
    desired = desired_;
  }
  for (std::size_t i = 0; i < q; ++i) {
    const std::size_t robot = i + 1;
    core::FollowerEkf& f = filters_[i];
    const bool measured = in[i].y && f.update(*in[i].y).status == core::UpdateStatus::kApplied;
    const core::State est = f.state();
    const Eigen::Matrix3d p = f.covariance();
    const core::InputMatrix g = core::input_matrix(est, d);
    const core::Velocity uf = ctrl_.command(est, g, desired[i], core::Setpoint::Zero(), ul);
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
    // The prediction to t + Tc under the inputs just sent gives psi_dot for det(Jbar).
    e.det_j(core::det_jbar_from_rate(est, f.predict(g, uf, ul).rate, ul));
    e.observable(std::abs(e.det_j()) > cfg_.observable_threshold);
    e.measured(measured);
    e.nees_valid(in[i].truth.has_value());
    e.nees(in[i].truth ? core::nees(core::estimation_error(*in[i].truth, est), p) : 0.0);
    e.rho_des(desired[i](0));
    e.psi_des(desired[i](1));
    e.leader_omega(ul(1));
    estimate_writer_.write(e);
  }
  if (clock_.now() > t + tc) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++counters_.missed_deadlines;  // commands out after the period they are for
  }
}

std::uint64_t EstimatorNode::commands_written() const {
  std::uint64_t n = 0;
  for (const auto& w : command_writers_) n += w->written();
  return n;
}

int EstimatorNode::run() {
  const std::size_t heartbeat_every = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(0.5 / sc_.tc)));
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
  runtime::await_discovery("estimator", clock_, [&] {
    for (std::size_t j = 0; j < obs_readers_.size(); ++j)
      if (obs_readers_[j]->matched() < 1 || command_writers_[j]->matched() < 1) return false;  // camera, executor
    return true;
  });
  for (std::size_t k = 0; k < sc_.steps() && !runtime::stop_requested(); ++k) {
    clock_.sleep_until(k * sc_.tc);
    cycle(k);
    if (k % heartbeat_every == 0) health(k * sc_.tc);
  }
  const transport::HealthCounters c = health(clock_.now());
  std::uint64_t frames = 0;
  for (const auto& r : obs_readers_) frames += r->received();
  std::cout << "estimator: " << estimate_writer_.written() << " estimates, " << commands_written()
            << " commands, " << frames << " observation frames, rejected " << c.rejected
            << ", missed deadlines " << c.missed_deadlines << "\n";
  return 0;
}

}  // namespace formation
