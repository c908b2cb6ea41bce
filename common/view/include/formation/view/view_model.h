#pragma once
// What the live view shows of a run, from the run's samples in their record
// form (idl/proto/record.proto): where each robot is, where the leader's
// filter believes each follower's marker is and how sure it is (the 2-sigma
// position ellipse), the desired slots, the followers' standing (lost,
// unobservable), det J, NEES and the range error against time, and each
// process's heartbeat. Pure: no DDS, no clock reads (the caller passes the wall
// time), no printing; formation_view feeds it live samples, and the same
// samples replayed (formation play) draw the same picture.

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "formation/core/model.h"
#include "record.pb.h"

namespace formation::view {

namespace pb = ::formation::proto;

/// An uncertainty ellipse in the world frame: centre [m], semi-axes [m]
/// (major a >= minor b) and the major axis's direction [rad, CCW from world x].
struct Ellipse {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double a = 0.0;
  double b = 0.0;
  double angle = 0.0;
};

/// The k-sigma ellipse of a 2-D Gaussian with covariance cov (symmetric,
/// positive semi-definite; a negative eigenvalue from round-off counts as 0).
Ellipse covariance_ellipse(const Eigen::Vector2d& centre, const Eigen::Matrix2d& cov, double k_sigma);

/// The follower's marker P in the world as the leader's estimate places it:
/// P = L + rho (cos(theta_L + psi), sin(theta_L + psi)) (docs/model.md, "Frames
/// and state"), and its covariance J P_{rho,psi} J^T to first order, J = dP/d(rho, psi)
/// (the leader's pose taken as exact: it is the leader's own).
struct PlacedEstimate {
  Eigen::Vector2d marker = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
};
PlacedEstimate place_estimate(const core::Pose& leader, double rho, double psi, const Eigen::Matrix3d& p);

/// The Jacobian dP/d(rho, psi) of place_estimate's marker, 2x2.
Eigen::Matrix2d placement_jacobian(const core::Pose& leader, double rho, double psi);

struct RobotView {
  std::uint32_t id = 0;
  double t = 0.0;  ///< simulated time of the pose [s]
  core::Pose pose;
};

struct EstimateView {
  std::uint32_t follower = 0;  ///< 1-based
  double t = 0.0;
  double rho = 0.0, psi = 0.0, beta = 0.0;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  double det_j = 0.0;
  std::optional<double> nees;
  bool observable = false, lost = false, measured = false;
  bool held = false;           ///< decentralized: its host holds it (the leader's input or camera silent)
  double marker_offset = 0.0;  ///< d [m]
  double rho_des = 0.0, psi_des = 0.0;  ///< the setpoint in force
  /// Placed with the leader's pose at t (none when no leader pose is known yet).
  std::optional<PlacedEstimate> placed;
  std::optional<Ellipse> ellipse;         ///< 2-sigma, of placed
  std::optional<Eigen::Vector2d> slot;    ///< the desired marker position (rho_des, psi_des) from the leader's pose
  std::optional<Eigen::Vector2d> truth;   ///< the true marker, from the follower's pose at t
  std::optional<double> range_error;      ///< rho estimate - true rho [m], both poses at t known
};

/// The leader's newest input (LeaderInput): its command and, when it flies
/// active sensing, the plan, the excitation and the planned path's pose.
struct LeaderInputView {
  double t = 0.0;
  double v = 0.0, omega = 0.0;  ///< commanded u_L
  bool active = false, excitation_on = false;
  double planned_omega = 0.0;
  core::Pose planned_pose;
  double cross_track = 0.0;  ///< [m]
};

struct ProcessView {
  std::string topic;           ///< formation/health/<process>
  std::uint32_t role = 0;      ///< transport::Role
  double t = 0.0;              ///< simulated time of its last heartbeat
  std::int64_t wall_ns = 0;    ///< when that heartbeat came [wall ns]
  std::uint64_t published = 0, received = 0, missed_deadlines = 0, safety_events = 0, rejected = 0;
};

/// A point kept for drawing the past: a robot's trail or a follower's charts.
struct HistoryPoint {
  /// kPlanned: the leader's planned path (active sensing), id 0.
  enum class Kind : std::uint8_t { kTrail = 0, kChart = 1, kPlanned = 2 };
  std::uint64_t seq = 0;   ///< 1, 2, ... in the order they were made
  Kind kind = Kind::kTrail;
  std::uint32_t id = 0;    ///< robot (trail) or follower (chart)
  double t = 0.0;
  /// Trail, planned: x, y, theta. Chart: det J, NEES (NaN: unknown), range error (NaN: truth unknown).
  double v[3] = {0, 0, 0};
};

struct ViewModelOptions {
  double trail_step = 0.05;  ///< [s, sim] between trail points per robot
  double chart_step = 0.04;  ///< [s, sim] between chart points per follower (the page's 25 frames a second)
  std::size_t history = 60000;  ///< points kept (oldest dropped): ~ 100 s of q = 8 at these steps
  double alive_within = 2.0;    ///< [s, wall] a process whose heartbeat is older is shown as silent
  std::size_t trail_points = 800;  ///< per robot, for trail(): 40 s at trail_step
  std::optional<std::string> validate() const;
};

class ViewModel {
 public:
  explicit ViewModel(ViewModelOptions options = {});

  /// Takes one sample (a RecordEntry of any kind; header, start, counts and
  /// the end are ignored). wall_ns: when it arrived (for the heartbeats' age).
  void ingest(const pb::RecordEntry& entry, std::int64_t wall_ns);

  const std::map<std::uint32_t, RobotView>& robots() const { return robots_; }
  const std::map<std::uint32_t, EstimateView>& estimates() const { return estimates_; }
  const std::map<std::string, ProcessView>& processes() const { return processes_; }
  /// A robot's recent trail (positions every trail_step, at most trail_points), oldest first.
  const std::deque<Eigen::Vector2d>& trail(std::uint32_t robot) const;
  /// The leader's newest input, once one came.
  const std::optional<LeaderInputView>& leader_input() const { return leader_input_; }
  /// The leader's planned path (active sensing; as trail()), oldest first.
  const std::deque<Eigen::Vector2d>& planned_trail() const { return planned_trail_; }
  /// The highest follower id seen in any sample (0: none yet).
  std::uint32_t max_follower() const { return max_follower_; }
  /// The newest simulated time seen.
  double latest_time() const { return latest_; }
  bool alive(const ProcessView& p, std::int64_t wall_ns) const;

  /// The history points after `after` (a seq; 0: all kept), oldest first, at most max.
  std::vector<HistoryPoint> history_since(std::uint64_t after, std::size_t max) const;
  std::uint64_t last_seq() const { return seq_; }

  /// The state as JSON for the web page: robots, estimates (placed, ellipse,
  /// slot, truth), the leader's input (with active sensing's excitation),
  /// processes, the NEES band of one run (3 dof, 95 %), and the history after
  /// *cursor (advanced to the newest sent).
  std::string frame_json(std::uint64_t* cursor, std::int64_t wall_ns, std::size_t max_history = 20000) const;

 private:
  void on_pose(const pb::PoseRec& r);
  void on_estimate(const pb::EstimateRec& r);
  void on_leader_input(const pb::LeaderInputRec& r);
  void resolve_pending();
  const core::Pose* pose_at(std::uint32_t robot, double t) const;
  void push(HistoryPoint::Kind kind, std::uint32_t id, double t, double a, double b, double c);

  ViewModelOptions opt_;
  std::map<std::uint32_t, RobotView> robots_;
  std::map<std::uint32_t, std::deque<RobotView>> recent_;  ///< per robot, the last poses (for truth at t)
  std::map<std::uint32_t, EstimateView> estimates_;
  std::map<std::uint32_t, std::deque<EstimateView>> pending_;  ///< estimates waiting for their poses
  std::map<std::string, ProcessView> processes_;
  std::map<std::uint32_t, double> last_trail_, last_chart_;
  std::map<std::uint32_t, std::deque<Eigen::Vector2d>> trails_;
  std::optional<LeaderInputView> leader_input_;
  std::deque<Eigen::Vector2d> planned_trail_;
  std::optional<double> last_planned_;
  std::deque<HistoryPoint> history_;
  std::uint64_t seq_ = 0;
  std::uint32_t max_follower_ = 0;
  double latest_ = 0.0;
};

}  // namespace formation::view
