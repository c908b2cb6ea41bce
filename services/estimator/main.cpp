// formation_estimator: the leader's estimator/controller. Every control period
// it computes beta_i = -xi_i + eta_i + pi (Eq. 3) from the latest view-angles,
// runs the EKF bank and the observability monitor, the controller (19)-(20) on
// the estimate, and publishes each follower's command, the leader's own input
// (from the scenario's trajectory) and the estimates.

#include <iostream>
#include <map>
#include <mutex>

#include "formation/core/angles.h"
#include "formation/core/controller.h"
#include "formation/core/ekf.h"
#include "formation/core/nees.h"
#include "formation/core/observability.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"

namespace formation {

class EstimatorNode {
 public:
  explicit EstimatorNode(const runtime::ServiceOptions& opt)
      : sc_(scenario::load_scenario(opt.scenario)),
        clock_(opt.epoch_ns, opt.time_scale),
        ctrl_(sc_.controller_config()),
        participant_({opt.domain, "estimator", opt.profiles, "", opt.udp_only}),
        command_writer_(participant_, transport::topics::kCommand, transport::QosKind::kStream, 256),
        leader_writer_(participant_, transport::topics::kLeaderInput, transport::QosKind::kStream, 256),
        estimate_writer_(participant_, transport::topics::kEstimate, transport::QosKind::kStream, 256),
        obs_reader_(participant_, transport::topics::kObservations, transport::QosKind::kStream,
                    [this](const msg::Observations& o) { on_observations(o); }, 8),
        pose_reader_(participant_, transport::topics::kPose, transport::QosKind::kStream,
                     [this](const msg::RobotPose& p) { on_pose(p); }, 8),
        setpoint_reader_(participant_, transport::topics::kSetpoint, transport::QosKind::kState,
                         [this](const msg::FormationSetpoint& s) { on_setpoint(s); }, 8) {
    for (const auto& f : sc_.followers) {
      filters_.emplace_back(sc_.ekf_params(), f.initial_estimate, sc_.p0());
      desired_.push_back(f.desired);
    }
  }

  int run() {
    const double tc = sc_.tc, d = sc_.d;
    const std::size_t q = sc_.follower_count();
    for (std::size_t k = 0; k < sc_.steps() && !runtime::stop_requested(); ++k) {
      const double t = k * tc;
      clock_.sleep_until(t + 0.3 * tc);  // after frame k's view-angles are out
      const core::Velocity ul = sc_.leader_input(k);
      publish_command(0, ul, t);
      msg::LeaderInput li;
      stamp(li.header(), t);
      li.v(ul(0));
      li.omega(ul(1));
      leader_writer_.write(li);
      std::lock_guard<std::mutex> lock(mutex_);
      for (std::size_t i = 0; i < q; ++i) {
        const std::size_t robot = i + 1;
        core::FollowerEkf& f = filters_[i];
        bool measured = false;
        const auto y = measurement(robot, t);
        if (y) measured = f.update(*y).status == core::UpdateStatus::kApplied;
        const core::State est = f.state();
        const Eigen::Matrix3d p = f.covariance();
        const core::InputMatrix g = core::input_matrix(est, d);
        const core::Velocity uf = ctrl_.command(est, g, desired_[i], core::Setpoint::Zero(), ul);
        publish_command(robot, uf, t);
        msg::FollowerEstimate e;
        e.follower(static_cast<uint32_t>(robot));
        stamp(e.header(), t);
        e.rho(est(0));
        e.psi(est(1));
        e.beta(est(2));
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) e.covariance()[3 * r + c] = p(r, c);
        e.eoj_sigma_min(core::observability(est, uf, ul, d).sigma_min);
        e.det_j(core::det_jbar_from_rate(est, f.predict(g, uf, ul).rate, ul));
        e.observable(std::abs(e.det_j()) > 0.05);
        e.measured(measured);
        const auto truth = true_state(robot, t);
        e.nees_valid(truth.has_value());
        e.nees(truth ? core::nees(core::estimation_error(*truth, est), p) : 0.0);
        e.rho_des(desired_[i](0));
        e.psi_des(desired_[i](1));
        e.leader_omega(ul(1));
        estimate_writer_.write(e);
      }
    }
    std::cout << "estimator: " << estimate_writer_.written() << " estimates, " << command_writer_.written()
              << " commands, " << obs_reader_.received() << " observation frames, rejected " << rejected_ << "\n";
    return 0;
  }

 private:
  struct Frame {
    double capture = -1.0;
    std::map<uint32_t, double> angles;  ///< seen targets only
  };

  void stamp(msg::Stamp& h, double t) {
    h.source(0);
    h.seq(++seq_);
    h.stamp_ns(static_cast<uint64_t>(runtime::SimClock::wall_ns()));
    h.sim_time(t);
  }

  void publish_command(std::size_t robot, const core::Velocity& u, double t) {
    msg::VelocityCommand c;
    c.robot(static_cast<uint32_t>(robot));
    stamp(c.header(), t);
    c.v(u(0));
    c.omega(u(1));
    command_writer_.write(c);
  }

  /// y = (psi_i, beta_i) from frames captured at t, or nothing.
  std::optional<core::Output> measurement(std::size_t robot, double t) const {
    const double tol = 0.5 * sc_.tc;
    auto leader = frames_.find(0), follower = frames_.find(static_cast<uint32_t>(robot));
    if (leader == frames_.end() || follower == frames_.end()) return std::nullopt;
    if (std::abs(leader->second.capture - t) > tol || std::abs(follower->second.capture - t) > tol) return std::nullopt;
    auto xi = leader->second.angles.find(2 * robot), psi = leader->second.angles.find(2 * robot + 1);
    auto eta = follower->second.angles.find(0);
    if (xi == leader->second.angles.end() || psi == leader->second.angles.end() || eta == follower->second.angles.end())
      return std::nullopt;
    return core::Output(psi->second, core::wrap_angle(-xi->second + eta->second + core::kPi));
  }

  std::optional<core::State> true_state(std::size_t robot, double t) const {
    auto l = poses_.find(0), f = poses_.find(static_cast<uint32_t>(robot));
    if (l == poses_.end() || f == poses_.end()) return std::nullopt;
    if (std::abs(l->second.second - t) > 0.5 * sc_.tc || std::abs(f->second.second - t) > 0.5 * sc_.tc)
      return std::nullopt;
    return core::relative_state(l->second.first, f->second.first, sc_.d);
  }

  void on_observations(const msg::Observations& o) {
    Frame fr;
    fr.capture = o.capture_time();
    if (!std::isfinite(fr.capture)) {
      ++rejected_;
      return;
    }
    for (const auto& a : o.angles()) {
      if (!a.seen()) continue;
      if (!std::isfinite(a.angle()) || std::abs(a.angle()) > core::kPi + 1e-9) {
        ++rejected_;  // out of range or non-finite: not a view-angle
        continue;
      }
      fr.angles[a.target()] = a.angle();
    }
    std::lock_guard<std::mutex> lock(mutex_);
    Frame& cur = frames_[o.robot()];
    if (fr.capture < cur.capture) {
      ++rejected_;  // stale
      return;
    }
    cur = std::move(fr);
  }

  void on_pose(const msg::RobotPose& p) {
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.theta())) return;
    std::lock_guard<std::mutex> lock(mutex_);
    poses_[p.robot()] = {core::Pose{p.x(), p.y(), p.theta()}, p.header().sim_time()};
  }

  void on_setpoint(const msg::FormationSetpoint& s) {
    if (s.follower() < 1 || s.follower() > desired_.size() || !(s.rho() > 0.0) || !std::isfinite(s.psi())) {
      ++rejected_;
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    desired_[s.follower() - 1] = core::Setpoint(s.rho(), core::wrap_angle(s.psi()));
  }

  scenario::Scenario sc_;
  runtime::SimClock clock_;
  core::FormationController ctrl_;
  std::vector<core::FollowerEkf> filters_;
  std::vector<core::Setpoint> desired_;
  std::mutex mutex_;
  std::map<uint32_t, Frame> frames_;
  std::map<uint32_t, std::pair<core::Pose, double>> poses_;
  std::atomic<std::uint64_t> rejected_{0};
  std::uint64_t seq_ = 0;
  transport::Participant participant_;
  transport::Writer<msg::VelocityCommand> command_writer_;
  transport::Writer<msg::LeaderInput> leader_writer_;
  transport::Writer<msg::FollowerEstimate> estimate_writer_;
  transport::Reader<msg::Observations> obs_reader_;
  transport::Reader<msg::RobotPose> pose_reader_;
  transport::Reader<msg::FormationSetpoint> setpoint_reader_;
};

}  // namespace formation

int main(int argc, char** argv) {
  CLI::App app{"Leader estimator/controller"};
  formation::runtime::ServiceOptions opt;
  opt.add_to(app);
  CLI11_PARSE(app, argc, argv);
  return formation::runtime::run_service("formation_estimator", opt, [&] {
    formation::EstimatorNode node(opt);
    return node.run();
  });
}
