#include "formation/vision/blob_detector.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace formation::vision {

bool hsv_in_range(const scenario::HsvRange& r, int h, int s, int v) {
  const bool hue = r.h_min <= r.h_max ? (h >= r.h_min && h <= r.h_max)
                                      : (h >= r.h_min || h <= r.h_max);  // wraps around red
  return hue && s >= r.s_min && s <= r.s_max && v >= r.v_min && v <= r.v_max;
}

std::optional<std::string> DetectorConfig::validate() const {
  if (targets.empty()) return "detector needs at least one target colour";
  if (targets.size() > 8) return "detector supports at most 8 target colours";
  if (!(min_area_px > 0.0)) return "min_area_px must be > 0";
  if (!(min_compactness >= 0.0 && min_compactness <= 1.0)) return "min_compactness must be in [0, 1]";
  return std::nullopt;
}

namespace {
constexpr int kBits = 5;
constexpr int kLevels = 1 << kBits;
inline int lut_index(const uchar* p) {
  return ((p[0] >> 3) << (2 * kBits)) | ((p[1] >> 3) << kBits) | (p[2] >> 3);
}
}  // namespace

BlobDetector::BlobDetector(const DetectorConfig& config) : config_(config) {
  if (auto err = config.validate()) throw std::invalid_argument(*err);
  // HSV of every cell centre in one cvtColor call.
  cv::Mat centres(1, kLevels * kLevels * kLevels, CV_8UC3), hsv;
  for (int i = 0; i < centres.cols; ++i) {
    const int b = i >> (2 * kBits), g = (i >> kBits) & (kLevels - 1), r = i & (kLevels - 1);
    centres.at<cv::Vec3b>(0, i) = cv::Vec3b(static_cast<uchar>(b * 8 + 4), static_cast<uchar>(g * 8 + 4),
                                            static_cast<uchar>(r * 8 + 4));
  }
  cv::cvtColor(centres, hsv, cv::COLOR_BGR2HSV);
  lut_.assign(static_cast<std::size_t>(centres.cols), 0);
  for (int i = 0; i < centres.cols; ++i) {
    const cv::Vec3b p = hsv.at<cv::Vec3b>(0, i);
    for (std::size_t t = 0; t < config.targets.size(); ++t)
      if (hsv_in_range(config.targets[t], p[0], p[1], p[2])) {
        lut_[i] = static_cast<std::uint8_t>(t + 1);  // first matching target wins
        break;
      }
  }
}

const std::vector<Blob>& BlobDetector::detect_blobs(const cv::Mat& bgr) {
  if (bgr.empty()) throw std::invalid_argument("detector: empty image");
  if (bgr.type() != CV_8UC3) throw std::invalid_argument("detector: image must be 8-bit BGR (CV_8UC3)");
  runs_.clear();
  row_start_.assign(static_cast<std::size_t>(bgr.rows) + 1, 0);
  const std::uint8_t* lut = lut_.data();
  // Pass 1: classify and run-length encode the sparse foreground.
  for (int y = 0; y < bgr.rows; ++y) {
    row_start_[y] = static_cast<int>(runs_.size());
    const uchar* p = bgr.ptr<uchar>(y);
    int x = 0;
    const int w = bgr.cols;
    while (x < w) {
      const int lab = lut[lut_index(p + 3 * x)];
      if (!lab) {
        ++x;
        continue;
      }
      const int x0 = x;
      while (x < w && lut[lut_index(p + 3 * x)] == lab) ++x;
      const int idx = static_cast<int>(runs_.size());
      runs_.push_back({y, x0, x, lab - 1, idx});
    }
  }
  row_start_[bgr.rows] = static_cast<int>(runs_.size());

  auto find = [&](int i) {
    while (runs_[i].parent != i) {
      runs_[i].parent = runs_[runs_[i].parent].parent;
      i = runs_[i].parent;
    }
    return i;
  };
  std::vector<std::pair<int, int>> touching;
  // Pass 2: 8-connected union of runs of one colour; note runs bordering another colour.
  for (int y = 0; y < bgr.rows; ++y) {
    for (int i = row_start_[y]; i < row_start_[y + 1]; ++i) {
      if (i + 1 < row_start_[y + 1] && runs_[i + 1].x0 == runs_[i].x1 && runs_[i + 1].label != runs_[i].label)
        touching.emplace_back(i, i + 1);
      if (y == 0) continue;
      for (int j = row_start_[y - 1]; j < row_start_[y]; ++j) {
        if (runs_[j].x1 < runs_[i].x0 || runs_[j].x0 > runs_[i].x1) continue;  // 8-connected overlap
        if (runs_[j].label == runs_[i].label) {
          const int a = find(i), b = find(j);
          if (a != b) runs_[std::max(a, b)].parent = std::min(a, b);
        } else {
          touching.emplace_back(i, j);
        }
      }
    }
  }
  // Pass 3: moments per component.
  struct Acc {
    double n = 0, sx = 0, sy = 0, sxx = 0, syy = 0;
    bool touch = false;
    int label = 0;
  };
  std::vector<int> slot(runs_.size(), -1);
  std::vector<Acc> acc;
  for (std::size_t i = 0; i < runs_.size(); ++i) {
    const int root = find(static_cast<int>(i));
    if (slot[root] < 0) {
      slot[root] = static_cast<int>(acc.size());
      acc.push_back({});
      acc.back().label = runs_[root].label;
    }
    Acc& a = acc[slot[root]];
    const Run& r = runs_[i];
    const double n = r.x1 - r.x0, x0 = r.x0, x1 = r.x1 - 1.0;
    a.n += n;
    a.sx += n * (x0 + x1) / 2.0;
    // sum of x^2 for x in [x0, x1]
    a.sxx += (x1 * (x1 + 1) * (2 * x1 + 1) - (x0 - 1) * x0 * (2 * x0 - 1)) / 6.0;
    a.sy += n * r.y;
    a.syy += n * static_cast<double>(r.y) * r.y;
  }
  for (const auto& [i, j] : touching) {
    acc[slot[find(i)]].touch = true;
    acc[slot[find(j)]].touch = true;
  }
  blobs_.clear();
  for (const Acc& a : acc) {
    if (a.n < config_.min_area_px) continue;
    Blob b;
    b.target = a.label;
    b.area = a.n;
    b.u = a.sx / a.n;
    b.v = a.sy / a.n;
    // Polar moment about the centroid, each pixel a unit square (+1/6 each).
    const double polar = (a.sxx - a.n * b.u * b.u) + (a.syy - a.n * b.v * b.v) + a.n / 6.0;
    b.compactness = std::min(1.0, a.n * a.n / (2.0 * M_PI * polar));
    b.touches_other = a.touch;
    b.occluded = b.compactness < config_.min_compactness ||
                 (b.touches_other && b.compactness < config_.min_compactness_touching);
    b.view_angle = config_.camera.view_angle(b.u, b.v);
    b.confidence = b.occluded ? 0.0 : b.compactness * std::min(1.0, b.area / (4.0 * config_.min_area_px));
    blobs_.push_back(b);
  }
  std::sort(blobs_.begin(), blobs_.end(), [](const Blob& x, const Blob& y) {
    return x.target != y.target ? x.target < y.target : x.area > y.area;
  });
  return blobs_;
}

std::vector<Observation> BlobDetector::detect(const cv::Mat& bgr) {
  std::vector<Observation> out(config_.targets.size());
  std::vector<char> done(config_.targets.size(), 0);
  for (const Blob& b : detect_blobs(bgr)) {
    if (done[b.target]) continue;
    done[b.target] = 1;  // the largest blob of the colour is the object; if it is cut, not seen
    if (b.occluded) continue;
    out[b.target] = {true, b.view_angle, b.area, b.confidence};
  }
  return out;
}

std::vector<Observation> baseline_detect(const cv::Mat& bgr, const DetectorConfig& config) {
  cv::Mat hsv, mask, mask2;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  std::vector<Observation> out(config.targets.size());
  for (std::size_t t = 0; t < config.targets.size(); ++t) {
    const scenario::HsvRange& r = config.targets[t];
    if (r.h_min <= r.h_max) {
      cv::inRange(hsv, cv::Scalar(r.h_min, r.s_min, r.v_min), cv::Scalar(r.h_max, r.s_max, r.v_max), mask);
    } else {  // red wraps: two ranges
      cv::inRange(hsv, cv::Scalar(r.h_min, r.s_min, r.v_min), cv::Scalar(179, r.s_max, r.v_max), mask);
      cv::inRange(hsv, cv::Scalar(0, r.s_min, r.v_min), cv::Scalar(r.h_max, r.s_max, r.v_max), mask2);
      mask |= mask2;
    }
    const cv::Moments m = cv::moments(mask, true);
    if (m.m00 < config.min_area_px) continue;
    const double u = m.m10 / m.m00, v = m.m01 / m.m00;
    out[t] = {true, config.camera.view_angle(u, v), m.m00, 1.0};
  }
  return out;
}

}  // namespace formation::vision
