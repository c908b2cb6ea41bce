#pragma once
// HSV colour-blob detection (Sec. II-B, V-B): per target colour, connected
// blobs, area and centroid, view-angle of the centroid about the principal point.
//
// Classification is one pass through a 32x32x32 BGR lookup table holding, per
// quantised colour, the bitmask of target HSV ranges it falls in (the ranges are
// applied to each cell's centre colour); blobs are found by run-length connected
// components on the sparse foreground. No cvtColor, no inRange per colour.

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "formation/scenario/scenario.h"
#include "formation/vision/camera_model.h"

namespace formation::vision {

/// One connected blob of one target colour.
struct Blob {
  int target = 0;             ///< index into DetectorConfig::targets
  double area = 0.0;          ///< [px]
  double u = 0.0, v = 0.0;    ///< centroid [px]
  double view_angle = 0.0;    ///< [rad]
  double compactness = 0.0;   ///< area^2 / (2 pi polar moment): 1 for a disc
  bool touches_other = false; ///< borders a blob of another target colour
  bool occluded = false;      ///< judged cut by another object (not reported as seen)
  double confidence = 0.0;    ///< in [0, 1]
};

/// A target's observation in one frame.
struct Observation {
  bool seen = false;          ///< false: occluded, out of view or too small
  double view_angle = 0.0;    ///< [rad], meaningful only when seen
  double area = 0.0;          ///< [px]
  double confidence = 0.0;
};

struct DetectorConfig {
  std::vector<scenario::HsvRange> targets;  ///< at most 8 colours
  CameraModel camera;
  double min_area_px = 4.0;
  double min_compactness = 0.55;           ///< below: cut by an occluder
  double min_compactness_touching = 0.75;   ///< when it borders another colour

  std::optional<std::string> validate() const;
};

class BlobDetector {
 public:
  explicit BlobDetector(const DetectorConfig& config);  ///< config must validate()

  /// All blobs of every target colour in a CV_8UC3 BGR image, largest first per target.
  /// Throws std::invalid_argument for an empty or non-BGR image.
  const std::vector<Blob>& detect_blobs(const cv::Mat& bgr);

  /// The largest unoccluded blob of each target colour (one object per colour).
  std::vector<Observation> detect(const cv::Mat& bgr);

  const DetectorConfig& config() const { return config_; }

 private:
  DetectorConfig config_;
  std::vector<std::uint8_t> lut_;  ///< 32^3 target bitmasks
  std::vector<Blob> blobs_;
  // Scratch reused across frames.
  struct Run {
    int y, x0, x1;  ///< [x0, x1)
    int label;      ///< target index
    int parent;     ///< union-find
  };
  std::vector<Run> runs_;
  std::vector<int> row_start_;
};

/// True when HSV (OpenCV scale) lies in range r; h_min > h_max wraps around red.
bool hsv_in_range(const scenario::HsvRange& r, int h, int s, int v);

/// The straightforward OpenCV pipeline (cvtColor to HSV, inRange and moments per
/// colour): the baseline the detector is benchmarked against. Returns per target
/// the centroid view-angle of all its pixels, or not seen.
std::vector<Observation> baseline_detect(const cv::Mat& bgr, const DetectorConfig& config);

}  // namespace formation::vision
