#pragma once
// The leader's estimator/controller. Every control period k (t = k Tc), as soon
// as the frames captured at t are in (or at t + frame_wait Tc without them), it
// computes beta_i = -xi_i + eta_i + pi (Eq. 3), runs the EKF bank (15)-(16) and
// the observability monitor (13)-(14), the controller (19)-(20) on the
// estimate, and publishes every follower's command, the leader's own input
// (from the scenario's trajectory) and the estimates.

#include <condition_variable>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "formation/core/controller.h"
#include "formation/core/delayed_fusion.h"
#include "formation/core/ekf.h"
#include "formation/core/standing.h"
#include "formation/runtime/runtime.h"
#include "formation/runtime/stamped_board.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"
#include "intake.h"

namespace formation {

struct EstimatorConfig {
  runtime::ServiceOptions service;
  /// Longest wait for a cycle's frames, in control periods after t_k.
  double frame_wait = 0.6;
  /// |det(Jbar)| above which a follower's range is flagged observable.
  double observable_threshold = 0.05;
  /// Fuse late frames at the step they were taken (core::DelayAwareEkf) and
  /// predict/command for the command links' nominal delay (taken from the
  /// --inject faults on cmd); false: the paper's fuse-on-arrival.
  bool delay_aware = false;
  std::size_t history = 100;  ///< delay-aware: steps back a frame may be fused
  /// A follower back from lost is re-initialised with its range unobserved
  /// (P = P0): it stands (u_F = 0) while the leader's motion makes the range
  /// observable, until the range's standard deviation is at most this
  /// fraction of the range estimate, or settle_max has passed. The law's first
  /// commands on an unsettled range (metres per second, far from formation)
  /// could send the filter off before it had converged.
  double settle_range_sd = 0.05;
  double settle_max = 1.2;  ///< [s], simulated
  /// Each step's inputs in the filters are replaced by the velocities the
  /// executors report their robots moved with (RobotPose::applied_v,
  /// applied_omega: a late command's step runs on the one before, a watchdog
  /// stop, a saturation); false: the commands sent, as the paper (which has
  /// them applied exactly).
  bool applied_inputs = true;

  std::optional<std::string> validate() const;
};

class EstimatorNode {
 public:
  explicit EstimatorNode(const EstimatorConfig& config);
  int run();

 private:
  using Frame = estimator::Frame;

  /// One follower's inputs of a cycle, copied out under the lock.
  struct CycleInputs {
    std::optional<core::Output> y;      ///< (psi, beta), when both frames are fresh (naive)
    std::vector<std::pair<std::size_t, core::Output>> late;  ///< (step taken, y) to fuse (delay-aware)
    std::optional<core::State> truth;   ///< from the true poses, when known
  };
  /// Delay-aware: the halves of one step's measurement of one follower.
  struct Halves {
    std::optional<std::pair<double, double>> leader;  ///< (psi, xi)
    std::optional<double> eta;
  };

  /// Samples from robot topic_robot's topic; anything else in them is refused.
  void on_observations(const msg::Observations& o, std::uint32_t topic_robot);
  void on_pose(const msg::RobotPose& p, std::uint32_t topic_robot);
  /// Whether camera's newest frame holds for capture time t (stamped t - Tc/4
  /// or later); false for a NaN t. Called with mutex_ held.
  bool frame_in(std::uint32_t camera, double t) const;
  void on_setpoint(const msg::FormationSetpoint& s);
  CycleInputs inputs(std::size_t robot, double t);  // takes the complete halves (delay-aware)
  void publish_command(std::size_t robot, const core::Velocity& u, double t);
  void cycle(std::size_t k);
  std::uint64_t commands_written() const;
  /// Steps each filter keeps: --history (delay-aware), and at least 2 lost_timeout.
  std::size_t filter_history() const;
  /// Restarts follower i's filter at s0 with P0, at control step `step`.
  void reinitialise(std::size_t i, const core::State& s0, std::size_t step);

  EstimatorConfig cfg_;
  scenario::Scenario sc_;
  runtime::SimClock clock_;
  core::FormationController ctrl_;
  /// One filter per follower. It keeps the last filter_history() steps: the
  /// delay-aware mode fuses late frames there; both modes redo the steps a
  /// follower's executor was dead for when they find out.
  std::vector<core::DelayAwareEkf> bank_;
  std::vector<core::InputDelay> expected_inputs_;  ///< per robot: as the filter expects them applied
  std::vector<std::map<std::size_t, Halves>> halves_;  ///< per follower, by step (guarded by mutex_)
  std::vector<bool> wait_for_camera_;              ///< cameras expected on time (no injected obs delay)
  std::uint64_t too_old_ = 0;
  /// Naive: capture times of the (leader, follower) frames last fused, per follower.
  std::vector<std::pair<double, double>> last_fused_;
  std::size_t first_step_ = 0;       ///< the step the loop started at (0, or later after a restart)
  bool hold_leader_ = false;         ///< restarted: the leader waits for its followers
  /// Per follower: tracked, lost (its camera or the leader's, or its executor,
  /// went silent) or settling (EstimatorConfig::settle_range_sd, settle_max).
  std::vector<core::FollowerStanding> standing_;
  std::vector<double> last_frame_;   ///< per camera: sim time its last frame arrived (guarded by mutex_)
  /// Per robot: sim time its executor's last pose arrived; negative until the
  /// first (a deployment without pose topics is not watched). Guarded by mutex_.
  std::vector<double> last_pose_;
  std::vector<std::size_t> last_pose_step_;  ///< per robot: step of its newest pose (guarded by mutex_)
  /// Per robot: (m, the velocity its executor reports it moved with over
  /// control step [m, m + 1)) in step order (a pose older than the newest is
  /// refused), not yet put into the filters (guarded by mutex_).
  std::vector<std::vector<core::AppliedReport>> moved_;
  /// Per robot: this cycle's share of moved_, the steps before it (the control thread's).
  std::vector<std::vector<core::AppliedReport>> moved_now_;
  /// Samples refused on receipt, by kind (for the final report; guarded by mutex_).
  struct Refused {
    std::uint64_t stale_frames = 0, implausible_frames = 0, stale_poses = 0, bad_poses = 0;
  } refused_;
  std::vector<core::Setpoint> desired_;  ///< guarded by mutex_ (setpoints arrive at run time)
  mutable std::mutex mutex_;
  /// Signalled once the frames the control cycle waits for are all in, not
  /// on each frame: at q followers that was q + 1 wake-ups of the cycle's
  /// thread per period, each to find a frame still missing.
  std::condition_variable frame_arrived_;
  double awaited_ = std::numeric_limits<double>::quiet_NaN();  ///< capture time the cycle waits for; NaN: none
  std::size_t awaited_missing_ = 0;  ///< waited-for cameras without a frame of awaited_ yet (guarded by mutex_)
  runtime::StampedBoard<Frame> frames_;
  runtime::StampedBoard<core::Pose> poses_;
  transport::HealthCounters counters_;
  transport::Stamper command_stamp_, leader_stamp_, estimate_stamp_;
  transport::Participant participant_;
  transport::Writer<msg::LeaderInput> leader_writer_;
  transport::Writer<msg::FollowerEstimate> estimate_writer_;
  transport::Heartbeat heartbeat_;
  std::vector<std::unique_ptr<transport::Writer<msg::VelocityCommand>>> command_writers_;  ///< by robot
  std::vector<std::unique_ptr<transport::Reader<msg::Observations>>> obs_readers_;
  std::vector<std::unique_ptr<transport::Reader<msg::RobotPose>>> pose_readers_;
  std::unique_ptr<transport::Reader<msg::FormationSetpoint>> setpoint_reader_;
};

}  // namespace formation
