#include "formation/vision/synthetic_camera.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>

namespace formation::vision {

SyntheticCameraConfig SyntheticCameraConfig::from(const scenario::CameraSpec& c) {
  SyntheticCameraConfig s;
  s.width = c.width;
  s.height = c.height;
  s.model = CameraModel::from(c);
  return s;
}

cv::Vec3b range_centre_bgr(const scenario::HsvRange& r) {
  int h = r.h_min <= r.h_max ? (r.h_min + r.h_max) / 2 : ((r.h_min + r.h_max + 180) / 2) % 180;
  const int s = std::max(r.s_min, std::min(r.s_max, 230));
  const int v = std::max(r.v_min, std::min(r.v_max, 210));
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(h, s, v)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  return bgr.at<cv::Vec3b>(0, 0);
}

SyntheticCamera::SyntheticCamera(const SyntheticCameraConfig& config, std::uint64_t seed)
    : config_(config), rng_(seed) {
  const int w = config.width, h = config.height;
  background_.create(h, w, CV_8UC3);
  const double half = 0.5 * std::min(w, h);
  std::uniform_int_distribution<int> tex(-6, 6);
  for (int y = 0; y < h; ++y) {
    auto* row = background_.ptr<cv::Vec3b>(y);
    for (int x = 0; x < w; ++x) {
      // Floor: low-saturation grey-brown, brightness varying across the image.
      const double gain = 1.0 + config.brightness_gradient * ((x + 0.5 * y) / (w + 0.5 * h) - 0.5) * 2.0;
      const int base = 120 + tex(rng_);
      row[x] = cv::Vec3b(cv::saturate_cast<uchar>(base * 0.92 * gain),
                         cv::saturate_cast<uchar>(base * 1.0 * gain),
                         cv::saturate_cast<uchar>(base * 1.06 * gain));
    }
  }
  const cv::Point c(static_cast<int>(std::lround(config.model.u0)),
                    static_cast<int>(std::lround(config.model.v0)));
  cv::circle(background_, c, static_cast<int>(config.hole_radius_frac * half), cv::Scalar(12, 12, 12),
             cv::FILLED);
}

std::vector<ObjectTruth> SyntheticCamera::render(const core::Pose& observer,
                                                 const std::vector<SceneObject>& objects,
                                                 cv::Mat& bgr) {
  const SyntheticCameraConfig& c = config_;
  background_.copyTo(bgr);
  const double half = 0.5 * std::min(c.width, c.height);
  const double r_in = c.ring_inner_frac * half, r_out = c.ring_outer_frac * half;
  std::vector<ObjectTruth> truth(objects.size());
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const SceneObject& o = objects[i];
    ObjectTruth& t = truth[i];
    t.id = o.id;
    t.distance = std::hypot(o.position.x() - observer.x, o.position.y() - observer.y);
    t.view_angle = core::view_angle(observer, o.position);
    const double r = r_in + (r_out - r_in) * std::exp(-t.distance / c.radius_scale_m);
    const double a = c.model.image_angle(t.view_angle);
    t.image_u = c.model.u0 + r * std::cos(a);
    t.image_v = c.model.v0 + r * std::sin(a);
    t.image_radius_px = c.pixels_per_radian * std::atan2(o.radius, std::max(t.distance, 1e-3));
    t.in_range = t.distance <= c.max_range && t.image_radius_px >= c.min_blob_radius_px;
  }
  // Painter's algorithm: far to near, with an id buffer for the visible fractions.
  std::vector<std::size_t> order(objects.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return truth[a].distance > truth[b].distance; });
  cv::Mat ids(c.height, c.width, CV_16U, cv::Scalar(0));
  std::vector<int> drawn(objects.size(), 0);
  constexpr int kShift = 4;  // sub-pixel centres: 1/16 px
  for (std::size_t i : order) {
    const ObjectTruth& t = truth[i];
    if (!t.in_range) continue;
    const cv::Point centre(static_cast<int>(std::lround(t.image_u * (1 << kShift))),
                           static_cast<int>(std::lround(t.image_v * (1 << kShift))));
    const int rad = static_cast<int>(std::lround(t.image_radius_px * (1 << kShift)));
    // The floor's lighting applies to the robots too.
    const double gain = 1.0 + c.brightness_gradient *
                                  ((t.image_u + 0.5 * t.image_v) / (c.width + 0.5 * c.height) - 0.5) * 2.0;
    const cv::Vec3b col = objects[i].bgr;
    const cv::Scalar colour(col[0] * gain, col[1] * gain, col[2] * gain);
    cv::circle(bgr, centre, rad, colour, cv::FILLED, cv::LINE_8, kShift);
    cv::Mat one(c.height, c.width, CV_8U, cv::Scalar(0));
    cv::circle(one, centre, rad, cv::Scalar(255), cv::FILLED, cv::LINE_8, kShift);
    drawn[i] = cv::countNonZero(one);
    ids.setTo(cv::Scalar(static_cast<double>(i + 1)), one);
  }
  for (std::size_t i = 0; i < objects.size(); ++i) {
    if (!drawn[i]) continue;
    cv::Mat mine = ids == static_cast<double>(i + 1);
    truth[i].visible_fraction = static_cast<double>(cv::countNonZero(mine)) / drawn[i];
  }
  if (c.pixel_noise_std > 0.0) {
    noise_.create(c.height, c.width, CV_16SC3);
    cv::RNG rng(rng_());
    rng.fill(noise_, cv::RNG::NORMAL, 0.0, c.pixel_noise_std);
    cv::Mat wide;
    bgr.convertTo(wide, CV_16SC3);
    wide += noise_;
    wide.convertTo(bgr, CV_8UC3);
  }
  return truth;
}

}  // namespace formation::vision
