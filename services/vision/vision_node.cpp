#include "vision_node.h"

#include "formation/loop/leader_loop.h"

#include <cmath>
#include <spdlog/spdlog.h>

#include "formation/core/angles.h"
#include "formation/vision/scene.h"

namespace formation {

std::optional<std::string> VisionConfig::validate() const {
  if (auto e = service.validate()) return e;
  if (robot < 0) return "--robot must be >= 0 (got " + std::to_string(robot) + ")";
  if (source != "geometric" && source != "render" && source.rfind("video:", 0) != 0)
    return "--source must be geometric, render or video:URI (got " + source + ")";
  return std::nullopt;
}

namespace {

void add(msg::Observations& m, int target, double angle, bool seen, double area, double conf) {
  msg::ViewAngle a;
  a.target(static_cast<std::uint32_t>(target));
  a.angle(core::wrap_angle(angle));
  a.seen(seen);
  a.area(area);
  a.confidence(conf);
  m.angles().push_back(a);
}

void add(msg::Observations& m, int target, const vision::Blob* b) {
  add(m, target, b ? b->view_angle : 0.0, b != nullptr, b ? b->area : 0.0, b ? b->confidence : 0.0);
}

/// The largest blob of a target colour if it is not occluded.
const vision::Blob* first_blob(const std::vector<vision::Blob>& blobs, int target) {
  for (const auto& b : blobs)
    if (b.target == target) return b.occluded ? nullptr : &b;
  return nullptr;
}
}  // namespace

VisionNode::VisionNode(const VisionConfig& config, std::shared_ptr<transport::Participant> shared, bool listen)
    : cfg_(runtime::validated(config)),
      sc_(scenario::load_scenario(cfg_.service.scenario)),
      clock_(cfg_.service.epoch_ns, cfg_.service.time_scale),
      geometric_(sc_.d, loop::CameraNoise::from_variances(sc_.psi_noise_var, sc_.beta_noise_var), cfg_.seed,
                 cfg_.service.trial),
      // Lockstep: the loop's thread takes each frame once its poses are in (no deadline to sleep to).
      listener_takes_(cfg_.source == "geometric" && !cfg_.service.lockstep),
      poses_(runtime::stamp_horizon(sc_.tc)),
      stamp_(static_cast<std::uint32_t>(cfg_.robot), cfg_.service.run_id()),
      participant_(shared ? shared
                          : std::make_shared<transport::Participant>(transport::participant_config(
                                cfg_.service, "vision" + std::to_string(cfg_.robot), cfg_.robot))),
      writer_(*participant_, transport::topics::observations(cfg_.robot), transport::QosKind::kStream,
              transport::kStreamHistory),
      heartbeat_(*participant_, transport::Role::kVision, static_cast<std::uint32_t>(cfg_.robot), listen) {
  const std::size_t q = sc_.follower_count();
  if (static_cast<std::size_t>(cfg_.robot) > q)
    throw std::invalid_argument("--robot must be in [0, " + std::to_string(q) + "] (got " +
                                std::to_string(cfg_.robot) + ")");
  for (std::size_t j = 0; j <= q; ++j)
    if (needs_pose(j))
      pose_readers_.push_back(std::make_unique<transport::Reader<msg::RobotPose>>(
          *participant_, transport::topics::pose(static_cast<std::uint32_t>(j)), transport::QosKind::kStream,
          [this, j](const msg::RobotPose& p) { on_pose(p, static_cast<std::uint32_t>(j)); }, 8));
  if (cfg_.source == "geometric") return;
  const bool leader = cfg_.robot == 0;
  const scenario::CameraSpec& cam = leader ? sc_.vision.leader_camera : sc_.vision.follower_camera;
  if (leader && q > sc_.vision.follower_colors.size())
    throw std::invalid_argument("camera source " + cfg_.source + " tells followers apart by colour: " +
                                std::to_string(q) + " followers but " +
                                std::to_string(sc_.vision.follower_colors.size()) + " follower colours");
  camera_ = std::make_unique<vision::SyntheticCamera>(vision::SyntheticCameraConfig::from(cam), cfg_.seed + cfg_.robot);
  vision::DetectorConfig dc;
  dc.camera = vision::CameraModel::from(cam);
  dc.min_area_px = sc_.vision.min_area_px;
  if (leader) {
    for (std::size_t j = 0; j < q; ++j) dc.targets.push_back(sc_.vision.follower_color(j));
    dc.targets.push_back(sc_.vision.marker_color);
  } else {
    dc.targets.push_back(sc_.vision.leader_color);
  }
  detector_ = std::make_unique<vision::BlobDetector>(dc);
  if (cfg_.source.rfind("video:", 0) == 0) video_ = std::make_unique<video::VideoSource>(cfg_.source.substr(6));
}

void VisionNode::on_pose(const msg::RobotPose& p, std::uint32_t topic_robot) {
  std::size_t k;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++counters_.received;
    if (!core::is_plausible({p.x(), p.y(), p.theta()}) || p.robot() != topic_robot ||
        p.header().source() != p.robot()) {
      ++counters_.rejected;
      return;
    }
    if (poses_.offer(p.robot(), core::Pose{p.x(), p.y(), p.theta()}, p.header().sim_time(), clock_.now()) !=
        runtime::Offer::kAccepted) {
      ++counters_.rejected;
      return;
    }
    if (next_frame_ > sc_.steps() || !poses_in(next_frame_)) return;
    k = next_frame_;
    if (!listener_takes_) {
      poses_ready_.notify_one();
      return;
    }
  }
  try {
    take_frame(k, false);
  } catch (...) {
    // Not into Fast DDS's thread, where it would abort the process: the
    // caller's thread rethrows it and the service exits with the error.
    std::lock_guard<std::mutex> lock(mutex_);
    if (!failure_) failure_ = std::current_exception();
  }
}

void VisionNode::rethrow_failure() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (failure_) std::rethrow_exception(failure_);
}

bool VisionNode::poses_in(std::size_t k) const {
  const double t = k * sc_.tc;
  const auto last = static_cast<std::uint32_t>(sc_.follower_count());
  for (std::uint32_t j = 0; j <= last; ++j) {
    const auto* e = poses_.find(j);
    if (needs_pose(j) && (!e || !loop::fresh_at(e->time, t, sc_.tc))) return false;
  }
  return true;
}

void VisionNode::take_frame(std::size_t k, bool at_deadline) {
  std::lock_guard<std::mutex> frame_lock(frame_mutex_);
  std::vector<core::Pose> poses;
  double capture = k * sc_.tc;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // Another thread may have taken it since (or the listener, frame k + 1).
    if (next_frame_ > k || (!at_deadline && !poses_in(k))) return;
    next_frame_ = k + 1;
    if (!snapshot(poses, capture)) return;
    // At the deadline without this step's pose of its own robot, a drawn frame
    // would repeat the last one's poses and capture time: receivers refuse a
    // frame no newer than the one they hold, so it is not sent (the step is
    // counted a missed deadline). A video frame is new whatever the poses.
    if (!video_ && capture <= last_capture_) return;
    last_capture_ = capture;
  }
  msg::Observations m;
  m.capture_time(capture);
  if (cfg_.source == "geometric")
    observe_geometric(poses, m);
  else
    observe_image(poses, m);  // outside mutex_: the pose listener must not wait for a render
  m.robot(static_cast<std::uint32_t>(cfg_.robot));
  stamp_(m.header(), m.capture_time());
  writer_.write(m);
}

void VisionNode::start() {
  // The first heartbeat, before the run, opens the transport to every peer (a
  // shared-memory port's first message blocks about 1/3 s: Heartbeat); it
  // must not fall on the first frame.
  runtime::await_discovery(
      "vision" + std::to_string(cfg_.robot), clock_, cfg_.service.start_dir,
      [&]() -> std::optional<std::string> {
        for (std::size_t j = 0; j < pose_readers_.size(); ++j)  // every robot it sees
          if (pose_readers_[j]->matched() < 1) return "pose reader " + std::to_string(j) + ": no writer";
        const int readers = 1 + (cfg_.service.recorder ? 1 : 0);  // the estimator (and the recorder)
        if (writer_.matched() < readers)
          return "observations writer: " + std::to_string(writer_.matched()) + " of " + std::to_string(readers) +
                 " readers";
        if (!heartbeat_.reaches(writer_.matched_peers())) return "heartbeat: not every peer's health reader";
        return std::nullopt;
      },
      [&] { heartbeat_.publish(std::min(0.0, clock_.now()), transport::HealthCounters{}); }, cfg_.service.realtime);
  if (cfg_.service.lockstep) clock_.enter_lockstep();
}

void VisionNode::begin(std::size_t first) {
  std::lock_guard<std::mutex> lock(mutex_);
  next_frame_ = first;
}

bool VisionNode::await_poses(std::size_t k) {
  auto taken = [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    return next_frame_ > k;
  };
  rethrow_failure();
  const double deadline = (k + 0.5) * sc_.tc;
  if (!listener_takes_) {
    std::unique_lock<std::mutex> lock(mutex_);
    const bool complete = clock_.wait_until(poses_ready_, lock, deadline, [&] { return poses_in(k); });
    counters_.missed_deadlines += !complete;
    return complete;
  }
  // Nobody signals a frame taken: this thread sleeps to the deadline (Tc/2 at
  // most), a wake-up off the frame's path instead of one on it.
  if (!taken()) clock_.sleep_until(deadline);
  rethrow_failure();
  const bool complete = taken();
  std::lock_guard<std::mutex> lock(mutex_);
  counters_.missed_deadlines += !complete;
  return complete;
}

void VisionNode::capture(std::size_t k) {
  if (runtime::heartbeat_due(k, sc_.tc, 2 * static_cast<std::size_t>(cfg_.robot) + 1)) publish_health(k * sc_.tc);
  take_frame(k, true);
}

transport::HealthCounters VisionNode::publish_health(double t) {
  transport::HealthCounters c;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    c = counters_;
  }
  c.published = writer_.written();
  heartbeat_.publish(t, c);
  return c;
}

void VisionNode::finish() {
  const transport::HealthCounters c = publish_health(clock_.now());
  spdlog::info("vision {}: published {} frames from its {} camera, late {}, rejected {}", cfg_.robot, c.published,
               cfg_.source, c.missed_deadlines, c.rejected);
}

int VisionNode::run() {
  start();
  const std::size_t first = runtime::join_step(clock_, sc_.tc);  // a restart joins now
  begin(first);
  for (std::size_t k = first; k <= sc_.steps() && !runtime::stop_requested(); ++k) {
    if (clock_.lockstep()) clock_.sleep_until(k * sc_.tc);  // lockstep: now is step k
    await_poses(k);
    capture(k);
  }
  finish();
  return 0;
}

bool VisionNode::snapshot(std::vector<core::Pose>& poses, double& capture) const {
  const std::size_t q = sc_.follower_count();
  poses.assign(q + 1, core::Pose{});
  for (std::size_t j = 0; j <= q; ++j) {
    if (!needs_pose(j)) continue;
    const auto* e = poses_.find(static_cast<std::uint32_t>(j));
    if (!e) return false;
    poses[j] = e->value;
    if (static_cast<int>(j) == cfg_.robot) capture = e->time;
  }
  return true;
}

bool VisionNode::needs_pose(std::size_t robot) const {
  return cfg_.robot == 0 || cfg_.source != "geometric" || robot == 0 || robot == static_cast<std::size_t>(cfg_.robot);
}

void VisionNode::observe_geometric(const std::vector<core::Pose>& poses, msg::Observations& m) {
  // The step the frame is of keys its noise (the same draws as `formation sim`'s for this seed).
  const auto k = static_cast<std::uint64_t>(std::max(0L, std::lround(m.capture_time() / sc_.tc)));
  const core::Pose& me = poses[cfg_.robot];
  if (cfg_.robot != 0) {
    const auto j = static_cast<std::uint32_t>(cfg_.robot);
    add(m, vision::body_id(0), geometric_.follower_sees(me, poses[0], j, k), true, 0, 1);
    return;
  }
  for (std::uint32_t j = 1; j < poses.size(); ++j) {
    const loop::LeaderSighting seen = geometric_.leader_sees(me, poses[j], j, k);
    add(m, vision::body_id(j), seen.xi, true, 0, 1);
    add(m, vision::marker_id(j), seen.psi, true, 0, 1);
  }
}

void VisionNode::observe_image(const std::vector<core::Pose>& poses, msg::Observations& m) {
  if (video_) {
    if (!video_->read(frame_)) throw std::runtime_error("video source " + video_->uri() + " ended");
  } else {
    camera_->render(poses[cfg_.robot], vision::robot_objects(poses, cfg_.robot, sc_.d, sc_.vision), frame_);
  }
  const std::vector<vision::Blob>& blobs = detector_->detect_blobs(frame_);
  if (cfg_.robot != 0) {
    add(m, vision::body_id(0), first_blob(blobs, 0));
    return;
  }
  // Leader: body j by its colour; markers share one colour and go to the
  // nearest body in angle (each marker to one follower).
  const std::size_t q = poses.size() - 1;
  const int marker_target = static_cast<int>(q);
  std::vector<const vision::Blob*> markers;
  for (const auto& b : blobs)
    if (b.target == marker_target && !b.occluded) markers.push_back(&b);
  for (std::size_t j = 1; j <= q; ++j) {
    const vision::Blob* body = first_blob(blobs, static_cast<int>(j - 1));
    add(m, vision::body_id(j), body);
    const vision::Blob* best = nullptr;
    auto gap = [&](const vision::Blob* mk) { return std::abs(core::wrap_angle(mk->view_angle - body->view_angle)); };
    if (body)
      for (const vision::Blob* mk : markers)
        if (mk && gap(mk) < 0.6 && (!best || gap(mk) < gap(best))) best = mk;
    for (auto*& mk : markers)
      if (mk == best) mk = nullptr;
    add(m, vision::marker_id(j), best);
  }
}

}  // namespace formation
