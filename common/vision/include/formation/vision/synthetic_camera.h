#pragma once
// Synthetic panoramic camera: renders what one robot's omnidirectional camera
// sees of the others, given the true world poses. The mirror model here (radius
// and blob size shrinking with distance) is the renderer's alone: the detector
// never uses it.

#include <cstdint>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "formation/core/model.h"
#include "formation/scenario/scenario.h"
#include "formation/vision/camera_model.h"

namespace formation::vision {

/// A coloured disc on a robot, seen by the camera.
struct SceneObject {
  Eigen::Vector2d position;  ///< world [m]
  double radius = 0.05;      ///< physical radius [m]
  cv::Vec3b bgr;             ///< colour
  int id = 0;                ///< caller's label, echoed in the truth
};

/// Ground truth of one object in one rendered frame.
struct ObjectTruth {
  int id = 0;
  double view_angle = 0.0;     ///< true view-angle [rad]
  double distance = 0.0;       ///< [m]
  bool in_range = false;       ///< drawn at all (near enough, big enough)
  double visible_fraction = 0.0;  ///< of its pixels, not covered by nearer objects
  double image_u = 0.0, image_v = 0.0;  ///< where its centre was drawn [px]
  double image_radius_px = 0.0;
};

struct SyntheticCameraConfig {
  int width = 320, height = 240;
  CameraModel model;
  double pixel_noise_std = 4.0;      ///< Gaussian noise per channel [grey levels]
  double brightness_gradient = 0.25; ///< relative brightness change across the image
  double hole_radius_frac = 0.22;    ///< dark centre hole, fraction of the half-height
  double ring_inner_frac = 0.30;     ///< image radius of far objects (fraction of half-height)
  double ring_outer_frac = 0.92;     ///< image radius of the nearest objects
  double radius_scale_m = 1.2;       ///< distance scale of the radius fall-off [m]
  double pixels_per_radian = 100.0;  ///< blob radius [px] = this * atan(radius / distance)
  double max_range = 4.0;            ///< objects farther are not drawn [m]
  double min_blob_radius_px = 0.9;   ///< smaller blobs are not drawn (too small to see)

  static SyntheticCameraConfig from(const scenario::CameraSpec& c);
};

class SyntheticCamera {
 public:
  explicit SyntheticCamera(const SyntheticCameraConfig& config, std::uint64_t seed = 1);

  /// Renders the view from `observer` into `bgr` (CV_8UC3, resized as needed);
  /// nearer objects occlude farther ones. Returns the truth per object, in order.
  std::vector<ObjectTruth> render(const core::Pose& observer, const std::vector<SceneObject>& objects,
                                  cv::Mat& bgr);

  const SyntheticCameraConfig& config() const { return config_; }

 private:
  SyntheticCameraConfig config_;
  std::mt19937_64 rng_;
  cv::Mat background_;  ///< floor, gradient, hole: drawn once
  cv::Mat noise_;
};

/// BGR colour at the centre of an HSV range (for rendering a target colour).
cv::Vec3b range_centre_bgr(const scenario::HsvRange& r);

}  // namespace formation::vision
