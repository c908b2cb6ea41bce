// Vision: angle conventions, red wrap-around, occlusion, principal point,
// video-file input, bad images.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/videoio.hpp>

#include "formation/vision/blob_detector.h"
#include "formation/vision/synthetic_camera.h"
#include "formation/video/video_source.h"

namespace formation {
namespace {

using core::kPi;

const scenario::HsvRange kRed{170, 10, 120, 255, 60, 255};
const scenario::HsvRange kGreen{50, 70, 120, 255, 60, 255};

struct Rig {
  vision::SyntheticCamera camera;
  vision::BlobDetector detector;
};

Rig rig(double u0 = 159.48, double v0 = 123.70, double offset = 0.0, bool mirrored = true) {
  vision::SyntheticCameraConfig c;
  c.model = {u0, v0, offset, mirrored};
  vision::DetectorConfig d;
  d.targets = {kRed, kGreen};
  d.camera = c.model;
  return {vision::SyntheticCamera(c, 1), vision::BlobDetector(d)};
}

vision::SceneObject robot(double x, double y, const scenario::HsvRange& colour, int id) {
  return {{x, y}, 0.05, vision::range_centre_bgr(colour), id};
}

double seen_angle(Rig& r, const core::Pose& observer, double x, double y) {
  cv::Mat frame;
  r.camera.render(observer, {robot(x, y, kGreen, 1)}, frame);
  const auto obs = r.detector.detect(frame);
  EXPECT_TRUE(obs[1].seen);
  return obs[1].view_angle;
}

TEST(Vision, RobotStraightAheadIsAtZero) {
  Rig r = rig();
  EXPECT_NEAR(seen_angle(r, {0, 0, 0}, 1.0, 0.0), 0.0, 0.01);
}

TEST(Vision, RobotOnTheLeftIsAtPlusHalfPi) {
  Rig r = rig();
  EXPECT_NEAR(seen_angle(r, {0, 0, kPi / 2}, -1.0, 0.0), kPi / 2, 0.01);  // facing +y, target at -x
}

TEST(Vision, RobotBehindIsAtPi) {
  Rig r = rig();
  EXPECT_NEAR(std::abs(seen_angle(r, {0, 0, 0}, -1.5, 0.0)), kPi, 0.01);
}

TEST(Vision, MountOffsetAndHandednessAreApplied) {
  Rig r = rig(159.48, 123.70, 0.3, false);
  EXPECT_NEAR(seen_angle(r, {0, 0, 0}, 0.0, 1.0), kPi / 2, 0.01);
}

TEST(Vision, OffCentrePrincipalPointGivesTrueAngles) {
  Rig r = rig(120.0, 100.0);
  for (double a : {-2.5, -1.0, 0.4, 2.0}) EXPECT_NEAR(seen_angle(r, {0, 0, 0}, std::cos(a), std::sin(a)), a, 0.01);
}

TEST(Vision, RedHueWrapsAround) {
  // A red whose hue straddles 0/180 is one blob, not two halves.
  Rig r = rig();
  cv::Mat frame;
  r.camera.render({0, 0, 0}, {robot(0.0, 1.0, kRed, 0)}, frame);
  const auto obs = r.detector.detect(frame);
  ASSERT_TRUE(obs[0].seen);
  EXPECT_NEAR(obs[0].view_angle, kPi / 2, 0.01);
  EXPECT_FALSE(obs[1].seen);
}

TEST(Vision, HsvRangeWrapsAroundRed) {
  EXPECT_TRUE(vision::hsv_in_range(kRed, 175, 200, 200));
  EXPECT_TRUE(vision::hsv_in_range(kRed, 3, 200, 200));
  EXPECT_FALSE(vision::hsv_in_range(kRed, 90, 200, 200));
}

TEST(Vision, FartherRobotBehindANearerOneIsNotSeen) {
  Rig r = rig();
  cv::Mat frame;
  // Same bearing; the green one nearly hides the red one.
  const auto truth = r.camera.render({0, 0, 0}, {robot(0.6, 0.0, kGreen, 1), robot(0.75, 0.02, kRed, 0)}, frame);
  ASSERT_LT(truth[1].visible_fraction, 1.0);
  const auto obs = r.detector.detect(frame);
  EXPECT_TRUE(obs[1].seen);
  EXPECT_FALSE(obs[0].seen) << "occluded red reported at " << obs[0].view_angle;
}

TEST(Vision, NothingReportedOnAnEmptyFrame) {
  Rig r = rig();
  cv::Mat frame;
  r.camera.render({0, 0, 0}, {}, frame);
  for (const auto& o : r.detector.detect(frame)) EXPECT_FALSE(o.seen);
}

TEST(Vision, RobotBeyondRangeIsNotSeen) {
  Rig r = rig();
  cv::Mat frame;
  r.camera.render({0, 0, 0}, {robot(6.0, 0.0, kGreen, 1)}, frame);
  EXPECT_FALSE(r.detector.detect(frame)[1].seen);
}

TEST(Vision, RejectsImagesThatAreNotBgr) {
  Rig r = rig();
  EXPECT_THROW(r.detector.detect(cv::Mat()), std::invalid_argument);
  EXPECT_THROW(r.detector.detect(cv::Mat(240, 320, CV_8UC1, cv::Scalar(0))), std::invalid_argument);
}

TEST(Vision, VideoFileRoundTrip) {
  Rig r = rig();
  const std::string path = (std::filesystem::temp_directory_path() / "formation_vision_test.avi").string();
  {
    cv::VideoWriter w(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30.0, cv::Size(320, 240));
    ASSERT_TRUE(w.isOpened());
    cv::Mat frame;
    for (int k = 0; k < 10; ++k) {
      const double a = -1.0 + 0.2 * k;
      r.camera.render({0, 0, 0}, {robot(std::cos(a), std::sin(a), kGreen, 1)}, frame);
      w.write(frame);
    }
  }
  video::VideoSource src(path);
  cv::Mat frame;
  int n = 0;
  while (src.read(frame)) {
    const auto obs = r.detector.detect(frame);
    ASSERT_TRUE(obs[1].seen) << "frame " << n;
    EXPECT_NEAR(obs[1].view_angle, -1.0 + 0.2 * n, 0.02) << "frame " << n;
    ++n;
  }
  EXPECT_EQ(n, 10);
  std::filesystem::remove(path);
}

TEST(Vision, MissingVideoFileNamesTheSource) {
  try {
    video::VideoSource src("/nonexistent/video.avi");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/video.avi"), std::string::npos);
  }
}

}  // namespace
}  // namespace formation
