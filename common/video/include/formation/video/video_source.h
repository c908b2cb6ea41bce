#pragma once
// Frames from cv::VideoCapture: a video file or a camera device, so a real
// robot's camera can feed the detector.

#include <opencv2/videoio.hpp>
#include <string>

namespace formation::video {

class VideoSource {
 public:
  /// uri: a file path, or "device:N" for camera N. Throws std::runtime_error
  /// naming the source when it cannot be opened.
  explicit VideoSource(const std::string& uri);

  /// Next frame as CV_8UC3 BGR; false at the end of the stream.
  bool read(cv::Mat& bgr);

  double fps() const;
  const std::string& uri() const { return uri_; }

 private:
  std::string uri_;
  cv::VideoCapture cap_;
};

}  // namespace formation::video
