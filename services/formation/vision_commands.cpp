// formation vision-eval / vision-demo: accuracy and speed of the detector on
// rendered panoramic frames, and annotated frames for a person to look at.

#include <algorithm>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <png.h>

#include <chrono>
#include <cstdio>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>

#include "commands.h"
#include "formation/core/angles.h"
#include "formation/vision/blob_detector.h"
#include "formation/vision/scene.h"
#include "formation/vision/synthetic_camera.h"

namespace formation::cli {
namespace {

/// Writes an 8-bit BGR image as PNG (libpng's simplified API); throws
/// std::runtime_error naming the file and libpng's reason.
void write_png(const std::string& path, const cv::Mat& bgr) {
  if (bgr.type() != CV_8UC3) throw std::invalid_argument(path + ": a PNG is written from 8-bit BGR only");
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  image.width = static_cast<png_uint_32>(bgr.cols);
  image.height = static_cast<png_uint_32>(bgr.rows);
  image.format = PNG_FORMAT_BGR;
  if (!png_image_write_to_file(&image, path.c_str(), 0, bgr.data, static_cast<png_int_32>(bgr.step), nullptr))
    throw std::runtime_error(path + ": cannot write PNG (" + image.message + ")");
}

using vision::SceneObject;

/// The evaluation's three target colours: a red robot (hue wraps), a green
/// robot and the marker colour (on the green robot).
struct EvalSetup {
  scenario::VisionSpec spec;
  vision::DetectorConfig detector;
  vision::SyntheticCameraConfig camera;
};

EvalSetup make_setup(int width, int height) {
  EvalSetup s;
  scenario::CameraSpec cam;
  cam.width = width;
  cam.height = height;
  // The paper's leader camera principal point, scaled to the image size.
  cam.u0 = 159.48 * width / 320.0;
  cam.v0 = 123.70 * height / 240.0;
  s.camera = vision::SyntheticCameraConfig::from(cam);
  s.camera.pixels_per_radian *= std::min(width / 320.0, height / 240.0);
  s.spec.leader_color = {170, 10, 120, 255, 60, 255};
  s.spec.follower_colors = {{50, 70, 120, 255, 60, 255}};
  s.spec.marker_color = {25, 35, 120, 255, 60, 255};
  s.detector.targets = {s.spec.leader_color, s.spec.follower_colors[0], s.spec.marker_color};
  s.detector.camera = s.camera.model;
  s.detector.min_area_px = 4.0;
  return s;
}

/// A random scene: robots 0 (red) and 1 (green, with marker) each present with
/// probability 0.85, 0.3 to 3 m from the observer, random headings.
std::vector<SceneObject> random_scene(std::mt19937_64& rng, const EvalSetup& s, bool empty) {
  std::uniform_real_distribution<double> dist(0.3, 3.0), ang(-core::kPi, core::kPi), u01(0, 1);
  std::vector<SceneObject> out;
  if (empty) return out;
  const cv::Vec3b colours[2] = {vision::range_centre_bgr(s.spec.leader_color),
                                vision::range_centre_bgr(s.spec.follower_colors[0])};
  const cv::Vec3b marker = vision::range_centre_bgr(s.spec.marker_color);
  for (int r = 0; r < 2; ++r) {
    if (u01(rng) > 0.85) continue;
    const double rr = dist(rng), a = ang(rng);
    const core::Pose p{rr * std::cos(a), rr * std::sin(a), ang(rng)};
    out.push_back({{p.x, p.y}, 0.05, colours[r], r});
    if (r == 1) out.push_back({core::marker_position(p, 0.1), 0.03, marker, 2});
  }
  return out;
}

}  // namespace

Command add_vision_eval_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("vision-eval", "Detector accuracy and speed on rendered frames");
  struct Args {
    int frames = 1000, width = 320, height = 240;
    std::uint64_t seed = 1;
    std::string out = "out/vision";
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--frames", a->frames, "Frames to render")->check(CLI::Range(1, 1000000))->capture_default_str();
  cmd->add_option("--width", a->width, "Image width [px]")->check(CLI::Range(64, 4096))->capture_default_str();
  cmd->add_option("--height", a->height, "Image height [px]")->check(CLI::Range(64, 4096))->capture_default_str();
  cmd->add_option("--seed", a->seed, "Random seed")->capture_default_str();
  cmd->add_option("--out", a->out, "Output directory")->capture_default_str();
  return {cmd, [a]() {
    cv::setNumThreads(1);  // single-thread figures for both pipelines
    const EvalSetup s = make_setup(a->width, a->height);
    vision::SyntheticCamera camera(s.camera, a->seed);
    vision::BlobDetector detector(s.detector);
    std::mt19937_64 rng(a->seed);
    cv::Mat frame;
    double sq = 0.0, t_det = 0.0, t_base = 0.0, sq_base = 0.0;
    long angles = 0, eligible = 0, detected = 0, false_det = 0, empty_frames = 0, mislocated = 0,
         occluded_targets = 0, base_angles = 0;
    for (int f = 0; f < a->frames; ++f) {
      const bool empty = f % 20 == 0;  // every 20th frame has no robot
      empty_frames += empty;
      const auto objects = random_scene(rng, s, empty);
      const auto truth = camera.render({0, 0, 0}, objects, frame);
      const auto t0 = std::chrono::steady_clock::now();
      const auto obs = detector.detect(frame);
      const auto t1 = std::chrono::steady_clock::now();
      const auto base = vision::baseline_detect(frame, s.detector);
      const auto t2 = std::chrono::steady_clock::now();
      t_det += std::chrono::duration<double>(t1 - t0).count();
      t_base += std::chrono::duration<double>(t2 - t1).count();
      for (int target = 0; target < 3; ++target) {
        const vision::ObjectTruth* tr = nullptr;
        for (std::size_t i = 0; i < objects.size(); ++i)
          if (objects[i].id == target) tr = &truth[i];
        const bool drawn = tr && tr->in_range && tr->visible_fraction > 0.0;
        if (!drawn) {
          false_det += obs[target].seen;
          continue;
        }
        const bool unoccluded = tr->visible_fraction >= 1.0;
        if (!unoccluded) {
          ++occluded_targets;
          if (obs[target].seen && std::abs(core::wrap_angle(obs[target].view_angle - tr->view_angle)) > 0.05)
            ++mislocated;
          continue;
        }
        ++eligible;
        if (!obs[target].seen) continue;
        ++detected;
        const double e = core::wrap_angle(obs[target].view_angle - tr->view_angle);
        sq += e * e;
        ++angles;
        if (base[target].seen) {
          const double eb = core::wrap_angle(base[target].view_angle - tr->view_angle);
          sq_base += eb * eb;
          ++base_angles;
        }
      }
    }
    nlohmann::json j;
    j["frames"] = a->frames;
    j["width"] = a->width;
    j["height"] = a->height;
    j["target_colours"] = 3;
    j["angle_rms_rad"] = angles ? std::sqrt(sq / angles) : 0.0;
    j["detection_rate"] = eligible ? static_cast<double>(detected) / eligible : 0.0;
    j["eligible_targets"] = eligible;
    j["false_detections"] = false_det;
    j["empty_frames"] = empty_frames;
    j["occluded_targets"] = occluded_targets;
    j["occluded_mislocated"] = mislocated;
    j["fps_detector"] = a->frames / t_det;
    j["fps_baseline"] = a->frames / t_base;
    j["speedup_vs_baseline"] = t_base / t_det;
    j["baseline_angle_rms_rad"] = base_angles ? std::sqrt(sq_base / base_angles) : 0.0;
    std::filesystem::create_directories(a->out);
    std::ofstream(a->out + "/vision.json") << j.dump(2) << "\n";
    const double rms = j["angle_rms_rad"], base_rms = j["baseline_angle_rms_rad"];
    std::printf("vision-eval: %d frames of %dx%d, 3 target colours, seed %llu\n", a->frames, a->width, a->height,
                static_cast<unsigned long long>(a->seed));
    std::printf("  angle error (RMS)   %.4f rad (%.2f deg); plain OpenCV pipeline %.4f rad\n", rms,
                rms * 180.0 / M_PI, base_rms);
    std::printf("  detection rate      %.1f %% of %ld unoccluded targets\n", 100.0 * j["detection_rate"].get<double>(),
                eligible);
    std::printf("  false detections    %ld (%ld empty frames among them)\n", false_det, empty_frames);
    std::printf("  occluded targets    %ld, of them mislocated by more than 0.05 rad %ld\n", occluded_targets,
                mislocated);
    std::printf("  frame rate          detector %.0f fps, plain OpenCV %.0f fps: %.2fx\n", a->frames / t_det,
                a->frames / t_base, t_base / t_det);
    std::printf("wrote %s/vision.json\n", a->out.c_str());
    return 0;
  }};
}

Command add_vision_demo_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("vision-demo", "Annotated rendered frames (PNG)");
  auto out = std::make_shared<std::string>("out/vision-demo");
  auto seed = std::make_shared<std::uint64_t>(3);
  cmd->add_option("--out", *out, "Output directory")->capture_default_str();
  cmd->add_option("--seed", *seed, "Random seed")->capture_default_str();
  return {cmd, [out, seed]() {
    const EvalSetup s = make_setup(320, 240);
    vision::SyntheticCamera camera(s.camera, *seed);
    vision::BlobDetector detector(s.detector);
    std::mt19937_64 rng(*seed);
    std::filesystem::create_directories(*out);
    const char* names[] = {"red", "green", "marker"};
    cv::Mat frame;
    for (int f = 0; f < 6; ++f) {
      const auto objects = random_scene(rng, s, false);
      const auto truth = camera.render({0, 0, 0}, objects, frame);
      cv::Mat big;
      cv::resize(frame, big, {}, 3.0, 3.0, cv::INTER_NEAREST);
      const cv::Point2d pp(s.camera.model.u0 * 3, s.camera.model.v0 * 3);
      cv::drawMarker(big, pp, {255, 255, 255}, cv::MARKER_CROSS, 12, 1);
      // Text boxes taken so far (the truth lines, the legend, the labels): a
      // label goes to the first free place below its blob's right, joined to it.
      std::vector<cv::Rect> taken;
      const auto font = cv::FONT_HERSHEY_SIMPLEX;
      const double scale = 0.45;
      auto place = [&](const std::string& text, cv::Point at) {
        int base = 0;
        const cv::Size size = cv::getTextSize(text, font, scale, 1, &base);
        cv::Rect box(at.x, at.y - size.height, size.width, size.height + base + 2);
        for (int tries = 0; tries < 40; ++tries) {
          box.x = std::clamp(box.x, 2, std::max(2, big.cols - box.width - 2));
          box.y = std::clamp(box.y, 2, std::max(2, big.rows - box.height - 2));
          if (std::none_of(taken.begin(), taken.end(), [&](const cv::Rect& r) { return (r & box).area() > 0; })) break;
          box.y += box.height + 1;
          if (box.y + box.height > big.rows) box.y = 2, box.x += 40;
        }
        taken.push_back(box);
        cv::rectangle(big, box, {40, 40, 40}, cv::FILLED);
        cv::putText(big, text, {box.x, box.y + size.height}, font, scale, {255, 255, 255}, 1, cv::LINE_AA);
        return box;
      };
      int line = 0;
      for (std::size_t i = 0; i < objects.size(); ++i) {
        char text[96];
        std::snprintf(text, sizeof text, "truth %s: %.3f rad, %.2f m, visible %.0f%%", names[objects[i].id],
                      truth[i].view_angle, truth[i].distance, 100 * truth[i].visible_fraction);
        place(text, {8, 18 + 18 * line++});
      }
      const char* legend[] = {"white circle: blob detected (label: its view-angle)", "red circle: blob occluded",
                              "grey line: from the principal point (+)"};
      for (int i = 0; i < 3; ++i) place(legend[i], {8, big.rows - 8 - 18 * (2 - i)});
      for (const vision::Blob& b : detector.detect_blobs(frame)) {
        const cv::Point2d c(b.u * 3, b.v * 3);
        const double r = 3 * std::sqrt(b.area / core::kPi) + 4;
        cv::circle(big, c, static_cast<int>(r), b.occluded ? cv::Scalar(0, 0, 255) : cv::Scalar(255, 255, 255), 1,
                   cv::LINE_AA);
        cv::line(big, pp, c, {200, 200, 200}, 1, cv::LINE_AA);
        char text[96];
        std::snprintf(text, sizeof text, "%s %.3f rad%s", names[b.target], b.view_angle,
                      b.occluded ? " (occluded)" : "");
        const cv::Rect box = place(text, cv::Point(static_cast<int>(c.x + r + 4), static_cast<int>(c.y)));
        cv::line(big, c, {box.x, box.y + box.height / 2}, {160, 160, 160}, 1, cv::LINE_AA);
      }
      const std::string path = *out + "/frame" + std::to_string(f) + ".png";
      write_png(path, big);
      std::cout << "wrote " << path << "\n";
    }
    return 0;
  }};
}

}  // namespace formation::cli
