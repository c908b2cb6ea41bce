#pragma once
// A scenario, loaded from a Protobuf text file (idl/proto/scenario.proto) and
// validated, as plain structs for the core, the simulator and the services.

#include <Eigen/Core>
#include <stdexcept>
#include <limits>
#include <string>
#include <vector>

#include "formation/core/controller.h"
#include "formation/core/ekf.h"
#include "formation/core/model.h"

namespace formation::scenario {

/// Raised by the loaders: the message names the file and the field, e.g.
/// "sim.pbtxt: follower[1].desired.rho must be > 0 (got -0.3)".
class ScenarioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One leader tract: constant input for `duration` seconds.
struct Segment {
  double duration = 0.0;  ///< [s]
  double v = 0.0;         ///< [m/s]
  double omega = 0.0;     ///< [rad/s]
};

struct FollowerSpec {
  std::string name;
  core::State initial;           ///< true s(0)
  core::Setpoint desired;        ///< s_r_des
  core::State initial_estimate;  ///< s_hat(0|-1)
};

/// HSV range, OpenCV scale (h in [0,180), s, v in [0,255]); h_min > h_max wraps.
struct HsvRange {
  int h_min = 0, h_max = 179, s_min = 0, s_max = 255, v_min = 0, v_max = 255;
};

struct CameraSpec {
  int width = 320;
  int height = 240;
  double u0 = 160.0;  ///< principal point [px]
  double v0 = 120.0;
  double mount_offset = 0.0;  ///< [rad]
  bool mirrored = true;
  double fps = 30.0;
};

struct VisionSpec {
  CameraSpec leader_camera;
  CameraSpec follower_camera;
  HsvRange leader_color;
  std::vector<HsvRange> follower_colors;  ///< cycled over followers
  HsvRange marker_color;
  double min_area_px = 4.0;
  /// Colour of follower i (0-based).
  const HsvRange& follower_color(std::size_t i) const {
    return follower_colors[i % follower_colors.size()];
  }
};

struct Scenario {
  std::string name;
  std::string source;  ///< file it came from, for messages
  std::string text;    ///< the text it was parsed from (kept in run records)
  double tc = 0.01;
  double d = 0.1;
  double duration = 40.0;
  core::Pose leader_initial_pose;
  std::vector<Segment> segments;
  bool loop = false;  ///< the segments repeat (else the last one holds to the end)
  std::vector<FollowerSpec> followers;
  Eigen::Vector3d p0_diag = Eigen::Vector3d::Constant(1e-2);
  Eigen::Vector3d q_diag = Eigen::Vector3d::Constant(1e-5);
  Eigen::Vector2d r_diag = Eigen::Vector2d::Constant(1e-4);
  double k1 = 1.0, k2 = 1.0;
  double psi_noise_var = 1e-4;   ///< synthetic measurement noise [rad^2]
  double beta_noise_var = 1e-4;
  VisionSpec vision;
  std::vector<std::string> inject;  ///< link fault specs (netem::parse_link_fault), checked at load
  double gate_nis = 0.0;            ///< innovation gate (0: none)
  double v_max = std::numeric_limits<double>::infinity();      ///< [m/s]
  double omega_max = std::numeric_limits<double>::infinity();  ///< [rad/s]
  double command_timeout = 0.03;    ///< [s] executor watchdog (default 3 tc)
  double lost_timeout = 0.1;        ///< [s] estimator: a silent camera's follower is lost (default 10 tc)

  std::size_t follower_count() const { return followers.size(); }
  /// Number of control periods: round(duration / tc).
  std::size_t steps() const;
  /// Leader input on [k tc, (k+1) tc) (the tract holding its midpoint; the last
  /// tract holds past its end).
  core::Velocity leader_input(std::size_t k) const;
  /// Leader input at time t [s] (the tract holding t).
  core::Velocity leader_input_at(double t) const;
  core::EkfParams ekf_params() const;
  Eigen::Matrix3d p0() const { return p0_diag.asDiagonal(); }
  core::ControllerConfig controller_config() const { return {d, k1, k2}; }
  /// World pose of follower i at t = 0 from its true s(0).
  core::Pose follower_initial_pose(std::size_t i) const;
};

/// Parses and validates scenario text; source names it in messages.
Scenario parse_scenario(const std::string& text, const std::string& source = "<text>");

/// Reads, parses and validates a .pbtxt file. Throws ScenarioError.
Scenario load_scenario(const std::string& path);

}  // namespace formation::scenario
