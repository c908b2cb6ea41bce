// formation_vision --robot R: the camera of robot R. Publishes, every camera
// period, the view-angles it sees: the leader's camera gives xi_j (follower j's
// centre) and psi_j (its marker P) for every follower, a follower's camera gives
// eta (the leader's centre). Sources: `geometric` (true angles from the poses
// plus the scenario's white noise), `render` (synthetic panoramic image and the
// HSV blob detector), or a video file/device (`--video URI`, detector only).

#include <iostream>
#include <map>
#include <mutex>
#include <random>

#include "formation/core/angles.h"
#include "formation/runtime/runtime.h"
#include "formation/scenario/scenario.h"
#include "formation/transport/transport.h"
#include "formation/vision/blob_detector.h"
#include "formation/vision/scene.h"
#include "formation/vision/synthetic_camera.h"
#include "formation/vision/video_source.h"

namespace formation {

class VisionNode {
 public:
  VisionNode(const runtime::ServiceOptions& opt, int robot, const std::string& source, std::uint64_t seed)
      : sc_(scenario::load_scenario(opt.scenario)),
        robot_(robot),
        source_(source),
        clock_(opt.epoch_ns, opt.time_scale),
        rng_(seed * 7919 + static_cast<std::uint64_t>(robot)),
        participant_({opt.domain, "vision" + std::to_string(robot), opt.profiles, "", opt.udp_only}),
        writer_(participant_, transport::topics::kObservations, transport::QosKind::kStream, 256),
        pose_reader_(participant_, transport::topics::kPose, transport::QosKind::kStream,
                     [this](const msg::RobotPose& p) { on_pose(p); }, 8) {
    const std::size_t q = sc_.follower_count();
    if (robot < 0 || static_cast<std::size_t>(robot) > q)
      throw std::invalid_argument("--robot must be in [0, " + std::to_string(q) + "]");
    if (source_ != "geometric" && source_ != "render" && source_.rfind("video:", 0) != 0)
      throw std::invalid_argument("--source must be geometric, render or video:URI (got " + source_ + ")");
    if (source_ != "geometric") {
      const scenario::CameraSpec& cam = robot == 0 ? sc_.vision.leader_camera : sc_.vision.follower_camera;
      if (robot == 0 && q > sc_.vision.follower_colors.size())
        throw std::invalid_argument("camera source " + source_ + " tells followers apart by colour: " +
                                    std::to_string(q) + " followers but " +
                                    std::to_string(sc_.vision.follower_colors.size()) + " follower colours");
      camera_ = std::make_unique<vision::SyntheticCamera>(vision::SyntheticCameraConfig::from(cam), seed + robot);
      vision::DetectorConfig dc;
      dc.camera = vision::CameraModel::from(cam);
      dc.min_area_px = sc_.vision.min_area_px;
      if (robot == 0) {
        for (std::size_t j = 0; j < q; ++j) dc.targets.push_back(sc_.vision.follower_color(j));
        dc.targets.push_back(sc_.vision.marker_color);
      } else {
        dc.targets.push_back(sc_.vision.leader_color);
      }
      detector_ = std::make_unique<vision::BlobDetector>(dc);
      if (source_.rfind("video:", 0) == 0) video_ = std::make_unique<vision::VideoSource>(source_.substr(6));
    }
  }

  int run() {
    const double period = sc_.tc;  // one frame per control period (the paper's assumption)
    std::uint64_t seq = 0;
    for (std::size_t k = 0; k <= sc_.steps() && !runtime::stop_requested(); ++k) {
      // A tenth of a period after the executors publish the poses of frame k.
      clock_.sleep_until((k + 0.1) * period);
      msg::Observations m;
      if (!observe(k * period, m)) continue;
      m.robot(static_cast<uint32_t>(robot_));
      m.header().source(static_cast<uint32_t>(robot_));
      m.header().seq(++seq);
      m.header().stamp_ns(static_cast<uint64_t>(runtime::SimClock::wall_ns()));
      writer_.write(m);
    }
    std::cout << "vision " << robot_ << ": published " << writer_.written() << " frames\n";
    return 0;
  }

 private:
  void on_pose(const msg::RobotPose& p) {
    if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.theta())) return;
    std::lock_guard<std::mutex> lock(mutex_);
    poses_[p.robot()] = {core::Pose{p.x(), p.y(), p.theta()}, p.header().sim_time()};
  }

  static void add(msg::Observations& m, int target, double angle, bool seen, double area, double conf) {
    msg::ViewAngle a;
    a.target(static_cast<uint32_t>(target));
    a.angle(core::wrap_angle(angle));
    a.seen(seen);
    a.area(area);
    a.confidence(conf);
    m.angles().push_back(a);
  }

  /// Fills m with this frame's angles; false if the poses it needs are missing.
  bool observe(double t, msg::Observations& m) {
    const std::size_t q = sc_.follower_count();
    std::vector<core::Pose> poses(q + 1);
    double capture = t;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      for (std::size_t j = 0; j <= q; ++j) {
        auto it = poses_.find(static_cast<uint32_t>(j));
        if (it == poses_.end()) return false;
        poses[j] = it->second.first;
        if (static_cast<int>(j) == robot_) capture = it->second.second;
      }
    }
    m.header().sim_time(capture);
    m.capture_time(capture);
    if (source_ == "geometric") {
      std::normal_distribution<double> n(0.0, 1.0);
      const double psi_std = std::sqrt(sc_.psi_noise_var), half_beta_std = std::sqrt(sc_.beta_noise_var / 2.0);
      const core::Pose& me = poses[robot_];
      if (robot_ == 0) {
        for (std::size_t j = 1; j <= q; ++j) {
          add(m, vision::body_id(j), core::view_angle(me, {poses[j].x, poses[j].y}) + half_beta_std * n(rng_), true, 0, 1);
          add(m, vision::marker_id(j), core::view_angle(me, core::marker_position(poses[j], sc_.d)) + psi_std * n(rng_),
              true, 0, 1);
        }
      } else {
        add(m, vision::body_id(0), core::view_angle(me, {poses[0].x, poses[0].y}) + half_beta_std * n(rng_), true, 0, 1);
      }
      return true;
    }
    if (video_) {
      if (!video_->read(frame_)) throw std::runtime_error("video source " + video_->uri() + " ended");
    } else {
      camera_->render(poses[robot_], vision::robot_objects(poses, robot_, sc_.d, sc_.vision), frame_);
    }
    const std::vector<vision::Blob>& blobs = detector_->detect_blobs(frame_);
    if (robot_ != 0) {
      const auto obs = first_blob(blobs, 0);
      add(m, vision::body_id(0), obs ? obs->view_angle : 0.0, obs != nullptr, obs ? obs->area : 0, obs ? obs->confidence : 0);
      return true;
    }
    // Leader: body j by its colour; markers share one colour and go to the
    // nearest body in angle (each marker to one follower).
    const int marker_target = static_cast<int>(q);
    std::vector<const vision::Blob*> markers;
    for (const auto& b : blobs)
      if (b.target == marker_target && !b.occluded) markers.push_back(&b);
    for (std::size_t j = 1; j <= q; ++j) {
      const vision::Blob* body = first_blob(blobs, static_cast<int>(j - 1));
      add(m, vision::body_id(j), body ? body->view_angle : 0.0, body != nullptr, body ? body->area : 0,
          body ? body->confidence : 0);
      const vision::Blob* best = nullptr;
      if (body)
        for (auto*& mk : markers)
          if (mk && std::abs(core::wrap_angle(mk->view_angle - body->view_angle)) < 0.6 &&
              (!best || std::abs(core::wrap_angle(mk->view_angle - body->view_angle)) <
                            std::abs(core::wrap_angle(best->view_angle - body->view_angle))))
            best = mk;
      for (auto*& mk : markers)
        if (mk == best) mk = nullptr;
      add(m, vision::marker_id(j), best ? best->view_angle : 0.0, best != nullptr, best ? best->area : 0,
          best ? best->confidence : 0);
    }
    return true;
  }

  /// The largest blob of a target colour if it is not occluded.
  static const vision::Blob* first_blob(const std::vector<vision::Blob>& blobs, int target) {
    for (const auto& b : blobs)
      if (b.target == target) return b.occluded ? nullptr : &b;
    return nullptr;
  }

  scenario::Scenario sc_;
  int robot_;
  std::string source_;
  runtime::SimClock clock_;
  std::mt19937_64 rng_;
  std::mutex mutex_;
  std::map<uint32_t, std::pair<core::Pose, double>> poses_;
  std::unique_ptr<vision::SyntheticCamera> camera_;
  std::unique_ptr<vision::BlobDetector> detector_;
  std::unique_ptr<vision::VideoSource> video_;
  cv::Mat frame_;
  transport::Participant participant_;
  transport::Writer<msg::Observations> writer_;
  transport::Reader<msg::RobotPose> pose_reader_;
};

}  // namespace formation

int main(int argc, char** argv) {
  CLI::App app{"Vision service for one robot"};
  formation::runtime::ServiceOptions opt;
  int robot = 0;
  std::string source = "geometric";
  std::uint64_t seed = 1;
  opt.add_to(app);
  app.add_option("--robot", robot, "Robot id (0 = leader)")->required();
  app.add_option("--source", source, "geometric | render | video:URI")->capture_default_str();
  app.add_option("--seed", seed, "Noise seed")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  return formation::runtime::run_service("formation_vision", opt, [&] {
    formation::VisionNode node(opt, robot, source, seed);
    return node.run();
  });
}
