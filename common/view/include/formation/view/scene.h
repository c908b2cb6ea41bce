#pragma once
// The live view's picture in Foxglove's well-known schemas (idl/proto/foxglove):
// a 3D scene (foxglove.SceneUpdate) and the robots' frames
// (foxglove.FrameTransforms), frame "world" with z up, robots in the z = 0 plane.

#include <cstdint>

#include "formation/view/view_model.h"
#include "foxglove/FrameTransforms.pb.h"
#include "foxglove/SceneUpdate.pb.h"

namespace formation::view {

/// The frame a robot's pose gives: world -> robot<j> (yaw only).
inline std::string robot_frame(std::uint32_t robot) { return "robot" + std::to_string(robot); }

/// world -> robot<j> for every robot at its newest pose, stamped stamp_ns
/// [wall ns]: one message a frame (a 3D panel draws the newest transform; a
/// message per pose sample would be 100 a second a robot to every client).
::foxglove::FrameTransforms transforms_of(const ViewModel& model, std::int64_t stamp_ns);

/// The scene as the model has it, stamped stamp_ns [wall ns]: each robot (a box
/// and its heading arrow; the leader blue, followers grey), its trail, each
/// follower's estimated marker with its 2-sigma ellipse (green, amber when
/// unobservable, red when lost), its desired slot and a label with its standing.
::foxglove::SceneUpdate scene_update(const ViewModel& model, std::int64_t stamp_ns);
/// The same into *out, cleared first (reusing its elements: no allocation a frame).
void scene_update(const ViewModel& model, std::int64_t stamp_ns, ::foxglove::SceneUpdate* out);

}  // namespace formation::view
