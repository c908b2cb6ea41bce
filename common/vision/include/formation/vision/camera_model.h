#pragma once
// What the detector knows of a panoramic camera (model.md, "Panoramic camera"):
// the principal point, the mounting offset and the handedness. Nothing else.

#include <cmath>

#include "formation/core/angles.h"
#include "formation/scenario/scenario.h"

namespace formation::vision {

struct CameraModel {
  double u0 = 160.0, v0 = 120.0;  ///< principal point [px]
  double mount_offset = 0.0;      ///< [rad]
  bool mirrored = true;           ///< the mirror flips handedness

  static CameraModel from(const scenario::CameraSpec& c) {
    return {c.u0, c.v0, c.mount_offset, c.mirrored};
  }
  /// View-angle [rad] of image point (u, v), from the robot's heading, CCW, wrapped.
  double view_angle(double u, double v) const {
    const double a = std::atan2(v - v0, u - u0);
    return core::wrap_angle(mount_offset + (mirrored ? -a : a));
  }
  /// Image angle about the principal point of a view-angle (inverse of the above).
  double image_angle(double view) const {
    const double a = view - mount_offset;
    return mirrored ? -a : a;
  }
};

}  // namespace formation::vision
