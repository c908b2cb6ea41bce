// libFuzzer target: the HSV blob detector on arbitrary images. The first four
// bytes give the image size (1..640 x 1..480), the rest its BGR pixels
// (repeated to fill it). Expected: observations with finite angles in
// [-pi, pi], areas within the image, confidences in [0, 1].
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include <opencv2/core.hpp>

#include "formation/scenario/scenario.h"
#include "formation/vision/blob_detector.h"

using namespace formation;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 5) return 0;
  const int width = 1 + ((data[0] << 8 | data[1]) % 640), height = 1 + ((data[2] << 8 | data[3]) % 480);
  cv::Mat image(height, width, CV_8UC3);
  const std::size_t n = size - 4;
  for (std::size_t i = 0; i < image.total() * 3; ++i) image.data[i] = data[4 + i % n];
  // The leader's detector of the paper scenario: two follower colours and the marker.
  static vision::BlobDetector detector = [] {
    const scenario::Scenario sc =
        scenario::load_scenario(FORMATION_SOURCE_DIR "/deploy/scenarios/paper_simulation.pbtxt");
    vision::DetectorConfig c;
    c.camera = vision::CameraModel::from(sc.vision.leader_camera);
    c.min_area_px = sc.vision.min_area_px;
    for (std::size_t j = 0; j < sc.follower_count(); ++j) c.targets.push_back(sc.vision.follower_color(j));
    c.targets.push_back(sc.vision.marker_color);
    return vision::BlobDetector(c);
  }();
  for (const vision::Observation& o : detector.detect(image)) {
    if (!o.seen) continue;
    if (!std::isfinite(o.view_angle) || std::abs(o.view_angle) > M_PI + 1e-9) std::abort();
    if (!(o.area > 0.0 && o.area <= static_cast<double>(width) * height)) std::abort();
    if (!(o.confidence >= 0.0 && o.confidence <= 1.0)) std::abort();
  }
  return 0;
}
