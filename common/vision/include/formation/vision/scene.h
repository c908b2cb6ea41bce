#pragma once
// What the robots look like to the cameras: each robot a coloured cap over its
// centre C, each follower a marker P of the marker colour d ahead (Sec. II-B).

#include <vector>

#include "formation/core/model.h"
#include "formation/scenario/scenario.h"
#include "formation/vision/synthetic_camera.h"

namespace formation::vision {

struct Appearance {
  double body_radius = 0.05;    ///< cap over the centre [m]
  double marker_radius = 0.03;  ///< marker P [m]
};

/// Object ids are core::body_id / core::marker_id.
using core::body_id;
using core::marker_id;

/// Scene objects of all robots but `observer` (poses[0] is the leader).
std::vector<SceneObject> robot_objects(const std::vector<core::Pose>& poses, int observer, double d,
                                       const scenario::VisionSpec& vision,
                                       const Appearance& look = {});

}  // namespace formation::vision
