#pragma once
// When a follower counts as silent (lost): its executor's poses or the
// leader's (once heard from), or its camera's frames or the leader camera's,
// have not come for longer than the scenario's lost_timeout. The executor first: a simulated
// camera draws from the executor's poses, so it falls silent too. Times are
// simulated seconds, given by the caller (the service's clock, or the
// simulator's cycle deadline). Decentralized, a follower's host may also hold
// its robot after limits.leader_input_timeout of the leader's input's silence,
// or limits.leader_camera_timeout of the leader camera's (held_by).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

#include "formation/loop/leader_loop.h"

namespace formation::loop {

/// Decentralized holds [s] (limits.leader_input_timeout, leader_camera_timeout),
/// each > 0 and below lost_timeout; none: that stream's silence never holds.
struct HoldTimeouts {
  std::optional<double> leader_input;
  std::optional<double> leader_camera;
  /// The timeout of the hold `why` (kLeaderInput, kLeaderCamera); none for any other.
  std::optional<double> of(Silence why) const {
    return why == Silence::kLeaderInput ? leader_input : why == Silence::kLeaderCamera ? leader_camera : std::nullopt;
  }
};

class Liveness {
 public:
  /// followers >= 0; lost_timeout > 0 [s]; start [s]: cameras not heard from are timed from here.
  Liveness(std::size_t followers, double lost_timeout, double start = 0.0);

  /// A frame from camera (0: the leader's) arrived at t. Returns whether the
  /// camera had been silent for longer than lost_timeout (it is heard again).
  bool frame(std::uint32_t camera, double t);
  /// A pose of robot's for control step `step` arrived at t.
  void pose(std::uint32_t robot, std::size_t step, double t);
  /// Cameras not heard from by t are timed from t (the first cycle can take a while).
  void started(double t);
  /// Decentralized, on a follower's host: the leader's input (u_L) is watched
  /// too, timed from start until its first arrival; `holds` are held_by's.
  void watch_leader_input(const HoldTimeouts& holds, double start = 0.0);
  /// The leader's input arrived at t (watch_leader_input).
  void leader_input(double t);

  /// Follower j (1-based) at time now: its executor, the leader's executor,
  /// then the cameras, then the leader's input (watched).
  Silence of(std::size_t j, double now) const;
  /// Decentralized (watch_leader_input), at `now`: kLeaderCamera when the
  /// leader camera's frames have been silent for longer than
  /// holds.leader_camera, else kLeaderInput when the leader's input has for
  /// longer than holds.leader_input, else kNone (always for a hold not given,
  /// and centralized). They are the streams from the leader's host that a
  /// decentralized follower's loop runs on, so the executor watchdog's rule
  /// (core::CommandWatchdog) may apply to them: the follower stops until the
  /// stream is heard again (lost after lost_timeout, as of()). Neither is on
  /// by default: a loaded host's gaps hold its followers several times a
  /// second (docs/decentralized.md).
  Silence held_by(double now) const;
  /// When robot's poses (once heard from) have been silent at `now` for longer
  /// than lost_timeout: the step after its newest (its robot taken to stand from
  /// there); else nullopt.
  std::optional<std::size_t> stood_from(std::uint32_t robot, double now) const;
  /// The step of robot's newest pose (0 before any).
  std::size_t last_pose_step(std::size_t robot) const { return last_pose_step_[robot]; }

 private:
  double timeout_;
  std::vector<double> last_frame_;  ///< per camera
  std::vector<double> last_pose_;   ///< per robot; -inf until the first (a deployment without poses is not watched)
  std::vector<std::size_t> last_pose_step_;
  std::optional<double> last_input_;  ///< the leader's input's, when watched
  HoldTimeouts holds_;                ///< held_by's, when watched
};

}  // namespace formation::loop
