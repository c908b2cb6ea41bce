#include "formation/vision/scene.h"

namespace formation::vision {

std::vector<SceneObject> robot_objects(const std::vector<core::Pose>& poses, int observer, double d,
                                       const scenario::VisionSpec& vision, const Appearance& look) {
  std::vector<SceneObject> out;
  const cv::Vec3b marker = range_centre_bgr(vision.marker_color);
  for (std::size_t j = 0; j < poses.size(); ++j) {
    if (static_cast<int>(j) == observer) continue;
    const int robot = static_cast<int>(j);
    const cv::Vec3b body = range_centre_bgr(j == 0 ? vision.leader_color : vision.follower_color(j - 1));
    out.push_back({{poses[j].x, poses[j].y}, look.body_radius, body, body_id(robot)});
    if (j > 0) out.push_back({core::marker_position(poses[j], d), look.marker_radius, marker, marker_id(robot)});
  }
  return out;
}

}  // namespace formation::vision
