#pragma once
// The camera of one robot: every camera period it publishes the view-angles it
// sees. The leader's camera gives xi_j (follower j's centre) and psi_j (its
// marker P) for every follower; a follower's camera gives eta (the leader's
// centre). Sources: `geometric` (true angles from the poses plus the
// scenario's white noise), `render` (synthetic panoramic image and the HSV blob
// detector), or `video:URI` (a file or device, detector only).

#include <opencv2/core.hpp>

#include <condition_variable>
#include <exception>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>

#include "formation/core/model.h"
#include "formation/loop/camera.h"
#include "formation/runtime/runtime.h"
#include "formation/runtime/stamped_board.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"
#include "formation/vision/blob_detector.h"
#include "formation/vision/synthetic_camera.h"
#include "formation/video/video_source.h"

namespace formation {

struct VisionConfig {
  runtime::ServiceOptions service;
  int robot = 0;                     ///< 0 = leader, 1..q followers
  std::string source = "geometric";  ///< geometric | render | video:URI
  std::uint64_t seed = 1;            ///< noise seed (geometric, render)

  std::optional<std::string> validate() const;
};

class VisionNode {
 public:
  /// Loads the scenario, makes the camera source and the DDS entities; throws
  /// on failure. shared: a participant that hosts other robots' nodes too
  /// (formation_group); null: one of its own. listen: its heartbeat also listens
  /// (one node per participant needs to: Heartbeat).
  explicit VisionNode(const VisionConfig& config, std::shared_ptr<transport::Participant> shared = nullptr,
                      bool listen = true);
  /// Runs the scenario's frames (or until a stop request): start(), begin(),
  /// then await_poses(k) and capture(k) for every step, then finish(); returns the exit code.
  int run();

  // The steps of run(), for a process that drives many nodes from one thread
  // (formation_group). Not thread-safe against each other: one caller.
  //
  // A geometric camera's frame k is taken by the pose listener itself, as soon
  // as the last pose it draws (those at t_k = k Tc) is in: no hand-off to the
  // caller's thread, whose wake-up behind the period-start burst of every
  // other process was part of each frame's latency; the caller only polices
  // the deadline. A rendered or video frame (milliseconds of work; a device
  // read that blocks) is never taken in Fast DDS's thread: the listener wakes
  // the caller once the poses are in, and the caller takes it.

  /// Discovery and the run's start handshake (blocks until the run starts).
  void start();
  /// Frames are taken from step first on.
  void begin(std::size_t first);
  /// Returns once frame k is taken (geometric) or its poses are in (render,
  /// video), or at t_k + Tc/2 (simulated time), its deadline: false when that
  /// came first (counted late). Throws what taking a frame in the pose
  /// listener threw.
  bool await_poses(std::size_t k);
  /// Publishes the node's heartbeat every 0.5 s simulated; and frame k, from
  /// the newest poses held, unless the listener has taken it (no frame while a
  /// pose is missing).
  void capture(std::size_t k);
  /// The last heartbeat and the node's report on stdout.
  void finish();
  const runtime::SimClock& clock() const { return clock_; }

 private:
  /// A sample from robot topic_robot's pose topic; takes the next frame if it
  /// completes the poses that frame draws.
  void on_pose(const msg::RobotPose& p, std::uint32_t topic_robot);
  /// Whether every pose frame k draws is in (stamped t_k - Tc/4 or later). Called with mutex_ held.
  bool poses_in(std::size_t k) const;
  /// Takes frame k if it is still to be taken (next_frame_ <= k) and, unless
  /// at_deadline, only once poses_in(k): publishes it from the newest poses.
  void take_frame(std::size_t k, bool at_deadline);
  /// Rethrows, in the caller's thread, the first exception a frame taken by the pose listener threw.
  void rethrow_failure();
  /// Copies every robot's newest pose and this camera's pose time (the frame's
  /// capture time); false if a robot has none yet. Called with mutex_ held.
  bool snapshot(std::vector<core::Pose>& poses, double& capture) const;
  /// Whether this camera's frames depend on robot's pose.
  bool needs_pose(std::size_t robot) const;
  /// The node's heartbeat stamped t, with its counters (published frames); returns them.
  transport::HealthCounters publish_health(double t);
  void observe_geometric(const std::vector<core::Pose>& poses, msg::Observations& m);
  void observe_image(const std::vector<core::Pose>& poses, msg::Observations& m);

  VisionConfig cfg_;
  scenario::Scenario sc_;
  runtime::SimClock clock_;
  loop::GeometricCamera geometric_;  ///< source geometric: the view-angles with keyed noise
  /// Held while a frame is taken (the pose listener's threads and the
  /// caller's): one at a time, in step order. Taken before mutex_.
  std::mutex frame_mutex_;
  std::mutex mutex_;
  /// Whether the pose listener takes the frames (the geometric source).
  bool listener_takes_;
  /// Render and video sources: signalled once the poses of next_frame_ are in.
  std::condition_variable poses_ready_;
  /// The next step whose frame is to be taken; none before begin().
  std::size_t next_frame_ = std::numeric_limits<std::size_t>::max();
  double last_capture_ = -std::numeric_limits<double>::infinity();  ///< of the last frame sent [s]
  std::exception_ptr failure_;  ///< thrown while the pose listener took a frame
  runtime::StampedBoard<core::Pose> poses_;
  transport::HealthCounters counters_;
  std::unique_ptr<vision::SyntheticCamera> camera_;
  std::unique_ptr<vision::BlobDetector> detector_;
  std::unique_ptr<video::VideoSource> video_;
  cv::Mat frame_;
  transport::Stamper stamp_;
  std::shared_ptr<transport::Participant> participant_;
  transport::Writer<msg::Observations> writer_;
  transport::Heartbeat heartbeat_;
  std::vector<std::unique_ptr<transport::Reader<msg::RobotPose>>> pose_readers_;
};

}  // namespace formation
