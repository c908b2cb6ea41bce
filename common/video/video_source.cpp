#include "formation/video/video_source.h"

#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace formation::video {

VideoSource::VideoSource(const std::string& uri) : uri_(uri) {
  const std::string prefix = "device:";
  bool ok = false;
  if (uri.rfind(prefix, 0) == 0) {
    int index = -1;
    try {
      index = std::stoi(uri.substr(prefix.size()));
    } catch (const std::exception&) {
      throw std::runtime_error("video source '" + uri + "': expected device:N with N a camera index");
    }
    ok = cap_.open(index);
  } else {
    ok = cap_.open(uri);
  }
  if (!ok || !cap_.isOpened()) throw std::runtime_error("video source '" + uri + "': cannot be opened");
}

bool VideoSource::read(cv::Mat& bgr) {
  cv::Mat frame;
  if (!cap_.read(frame) || frame.empty()) return false;
  if (frame.type() == CV_8UC3) {
    bgr = frame;
  } else if (frame.type() == CV_8UC1) {
    cv::cvtColor(frame, bgr, cv::COLOR_GRAY2BGR);
  } else if (frame.type() == CV_8UC4) {
    cv::cvtColor(frame, bgr, cv::COLOR_BGRA2BGR);
  } else {
    throw std::runtime_error("video source '" + uri_ + "': unsupported frame type " + std::to_string(frame.type()));
  }
  return true;
}

double VideoSource::fps() const { return cap_.get(cv::CAP_PROP_FPS); }

}  // namespace formation::video
