#pragma once
// The estimator/controller. Every control period k (t = k Tc), as soon as the
// frames captured at t are in (or at t + frame_wait Tc without them), it
// computes beta_i = -xi_i + eta_i + pi (Eq. 3), runs the EKF bank (15)-(16) and
// the observability monitor (13)-(14), the controller (19)-(20) on the
// estimate, and publishes the followers' commands and estimates. Where it runs
// (docs/model.md, "Architectures"):
// - centralized, on the leader's host: every follower's loop, and the leader's
//   own input (the scenario's trajectory) to its executor and on leader_input;
// - decentralized, on follower j's host (--follower j): follower j's loop only,
//   fed the leader camera's (psi_j, xi_j), its own camera's eta_j and u_L from
//   leader_input; its command goes to its own executor and crosses no network;
// - decentralized, on the leader's host (no --follower): the plan, to the
//   leader's executor and on leader_input, and no filter.

#include <condition_variable>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "formation/core/delayed_fusion.h"
#include "formation/loop/leader_loop.h"
#include "formation/loop/link.h"
#include "formation/loop/liveness.h"
#include "formation/loop/pairing.h"
#include "formation/runtime/runtime.h"
#include "formation/runtime/stamped_board.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"
#include "intake.h"

namespace formation {

struct EstimatorConfig {
  runtime::ServiceOptions service;
  /// Longest wait for a cycle's frames, in control periods after t_k.
  double frame_wait = loop::kFrameWait;
  /// |det(Jbar)| above which a follower's range is flagged observable.
  double observable_threshold = loop::kDefaultObservableThreshold;
  /// Fuse late frames at the step they were taken (core::DelayAwareEkf) and
  /// predict/command for the command links' nominal delay (taken from the
  /// --inject faults on cmd); false: the paper's fuse-on-arrival.
  bool delay_aware = false;
  std::size_t history = loop::kDefaultHistory;  ///< delay-aware: steps back a frame may be fused
  double settle_range_sd = loop::kDefaultSettleRangeSd;  ///< loop::LoopConfig::settle_range_sd
  double settle_max = loop::kDefaultSettleMax;           ///< [s], simulated: loop::LoopConfig::settle_max
  /// Each step's inputs in the filters are replaced by the velocities the
  /// executors report their robots moved with (RobotPose::applied_v,
  /// applied_omega: a late command's step runs on the one before, a watchdog
  /// stop, a saturation); false: the commands sent, as the paper (which has
  /// them applied exactly).
  bool applied_inputs = true;
  /// Decentralized: the follower whose host this is (1-based; its loop only);
  /// 0: the leader's host. Centralized: must be 0 (refused with the scenario loaded).
  std::size_t follower = 0;

  std::optional<std::string> validate() const;
};

class EstimatorNode {
 public:
  /// shared: the participant to create its entities on (a group's, formation_group
  /// --estimators), else its own; listen: read the others' hellos (one node per
  /// participant does). Loads the scenario; throws on a bad one or a DDS failure.
  explicit EstimatorNode(const EstimatorConfig& config, std::shared_ptr<transport::Participant> shared = nullptr,
                         bool listen = true);
  int run();

 private:
  using Frame = estimator::Frame;

  /// Samples from robot topic_robot's topic; anything else in them is refused.
  void on_observations(const msg::Observations& o, std::uint32_t topic_robot);
  void on_pose(const msg::RobotPose& p, std::uint32_t topic_robot);
  /// Whether camera's newest frame holds for capture time t (stamped t - Tc/4
  /// or later); false for a NaN t. Called with mutex_ held.
  bool frame_in(std::uint32_t camera, double t) const;
  void on_setpoint(const msg::FormationSetpoint& s);
  /// Decentralized, on a follower's host: u_L of a step, from the leader's host.
  void on_leader_input(const msg::LeaderInput& li);
  /// A leader input delivered at sim time `at` (mutex_ held): the newest is the loop's u_L, and u_L is heard.
  struct InputSample;
  void take_input(const InputSample& s, double at);
  /// Whether u_L of the step at capture time t is in (mutex_ held); true where none is read.
  bool input_in(double t) const;
  /// This loop's index of follower f (1-based), or followers_.size() if it is not one of them.
  std::size_t index_of(std::uint32_t f) const;
  /// Waits (mutex_ held by lock) until every awaited camera's frame of t is in,
  /// at most frame_wait periods; returns whether they all came.
  bool await_frames(std::unique_lock<std::mutex>& lock, double t);
  /// Lockstep: a camera's frame of one step, in flight on its link.
  struct StepFrame {
    std::size_t step;
    Frame frame;
  };
  /// A frame's halves into the pairings (mutex_ held).
  void pair_halves(std::uint32_t camera, std::size_t step, const Frame& fr);
  /// Lockstep: a frame handed over by its link at sim time `at` (mutex_ held).
  void deliver(std::uint32_t camera, const StepFrame& f, double at);
  /// Lockstep: waits (mutex_ held by lock) until every camera's frame k and
  /// every robot's pose k are in, then takes what the links deliver by the
  /// cycle's deadline. Returns false on a stop request.
  bool await_lockstep(std::unique_lock<std::mutex>& lock, std::size_t k);
  /// The time cycle k's inputs are judged at: the clock's now, or in lockstep
  /// the cycle's frame deadline (as `formation sim`).
  double cycle_now(std::size_t k) const;
  /// Cycle k's inputs into in_ and leader_motion_ (mutex_ held).
  void gather(std::size_t k, double t);
  void publish_command(std::size_t robot, const core::Velocity& u, double t);
  /// Follower followers_[i]'s estimate.
  void publish_estimate(std::size_t i, const loop::FollowerStep& s, const core::Velocity& ul, double t);
  /// Logs what the loop reported and counts its safety events.
  void report(const std::vector<loop::LoopEvent>& events);
  void cycle(std::size_t k);
  std::uint64_t commands_written() const;

  EstimatorConfig cfg_;
  scenario::Scenario sc_;
  /// Which part of the loop this process is (see the top of this file).
  bool decentralized_ = false;
  std::uint32_t node_robot_ = 0;          ///< its host's robot: its health topic's and its Stamps' source
  std::vector<std::uint32_t> followers_;  ///< the followers (1-based) whose loops run here, in loop order
  std::vector<std::uint32_t> robots_;     ///< the robots whose frames and poses it reads: 0, then followers_ (none: the leader's host, decentralized, real time)
  bool plays_leader_ = false;             ///< it sends the leader's input (centralized, or the leader's host)
  runtime::SimClock clock_;
  /// The leader's loop (its filters, standings, law): the control thread's.
  loop::LeaderLoop loop_;
  std::vector<loop::FollowerInputs> in_;           ///< this cycle's, per follower
  loop::LeaderMotion leader_motion_;  ///< this cycle's share of moved_[0], and whether the leader's poses stopped
  std::vector<loop::FollowerStep> out_;
  std::vector<loop::LoopEvent> events_;
  std::vector<bool> wait_for_camera_;  ///< cameras expected on time (no injected obs delay)
  std::size_t first_step_ = 0;         ///< the step the loop started at (0, or later after a restart)
  /// Per follower: the halves of its measurements (guarded by mutex_).
  std::vector<loop::MeasurementPairing> pairing_;
  /// When a follower counts as silent (guarded by mutex_).
  loop::Liveness liveness_;
  /// Per robot: (m, the velocity its executor reports it moved with over
  /// control step [m, m + 1)) in step order (a pose older than the newest is
  /// refused), not yet put into the filters (guarded by mutex_).
  std::vector<std::vector<core::AppliedReport>> moved_;
  /// Lockstep, per camera: its link (obs faults in whole steps), the frames in
  /// flight on it, and the newest step received; per robot, its newest pose's
  /// step (guarded by mutex_).
  std::vector<loop::Link> cam_link_;
  std::vector<netem::DelayLine<StepFrame>> cam_line_;
  std::vector<long> frames_received_, poses_received_;
  /// Decentralized, on a follower's host: the newest u_L it has (none yet: the
  /// leader standing), and in lockstep its link (leader_input faults in whole
  /// steps), the inputs in flight on it and the newest step received (guarded by mutex_).
  struct InputSample {
    std::size_t step;
    core::Velocity u;
  };
  std::optional<InputSample> input_known_;
  loop::Link input_link_;
  netem::DelayLine<InputSample> input_line_;
  long inputs_received_ = -1;
  /// Decentralized lockstep, on the leader's host: per follower, the newest
  /// step of its host's estimate. The leader's command k waits for every
  /// follower's cycle k, so that its robot (and camera) never runs a step
  /// ahead of a follower's loop, as in formation sim (guarded by mutex_).
  std::vector<long> estimates_received_;
  bool awaited_input_ = false;  ///< the cycle waits for u_L of awaited_ too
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
  std::shared_ptr<transport::Participant> participant_;
  std::unique_ptr<transport::Writer<msg::LeaderInput>> leader_writer_;         ///< if plays_leader_
  std::unique_ptr<transport::Writer<msg::FollowerEstimate>> estimate_writer_;  ///< if followers_ is not empty
  transport::Heartbeat heartbeat_;
  /// By robot (q + 1; null for a robot whose commands are not this process's).
  std::vector<std::unique_ptr<transport::Writer<msg::VelocityCommand>>> command_writers_;
  std::vector<std::unique_ptr<transport::Reader<msg::Observations>>> obs_readers_;  ///< robots_'s
  std::vector<std::unique_ptr<transport::Reader<msg::RobotPose>>> pose_readers_;    ///< robots_'s
  std::unique_ptr<transport::Reader<msg::LeaderInput>> input_reader_;               ///< on a follower's host
  /// Decentralized, the leader's host with active sensing: its manoeuvre, from
  /// remote_, the followers' newest estimates (estimate_reader_'s).
  std::optional<loop::ActiveSensing> host_active_;
  std::optional<loop::RemoteOutlook> remote_;
  std::unique_ptr<transport::Reader<msg::FollowerEstimate>> estimate_reader_;       ///< estimates_received_'s
  std::unique_ptr<transport::Reader<msg::FormationSetpoint>> setpoint_reader_;
};

}  // namespace formation
