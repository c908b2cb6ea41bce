#pragma once
// What the estimator takes from an observations message, checked on receipt
// (deploy/TOPICS.md, "What receivers refuse"). No DDS here: the message types
// are plain classes, so the fuzz target (tests/fuzz) drives this directly.

#include <cstdint>
#include <map>
#include <optional>
#include <utility>

#include "formation.h"
#include "formation/core/model.h"

namespace formation::estimator {

/// A camera frame: the seen targets' view-angles [rad] by target id (core::body_id / marker_id).
using Frame = std::map<std::uint32_t, double>;

struct FrameIntake {
  bool valid = false;          ///< from the topic's robot, stamped by it; else refuse the message
  Frame angles;                ///< the seen targets with a view-angle in [-pi, pi]
  std::uint32_t rejected = 0;  ///< angles refused: non-finite or beyond pi
};

/// Reads message o that came on robot topic_robot's observations topic.
/// "Not seen" entries carry no angle and are skipped (predict only).
FrameIntake read_frame(const msg::Observations& o, std::uint32_t topic_robot);

/// The leader's half of follower i's measurement: (psi_i, xi_i), if its frame has both.
std::optional<std::pair<double, double>> leader_half(const Frame& leader, int follower);
/// The follower's half: eta_i (its view-angle to the leader), if seen.
std::optional<double> follower_half(const Frame& follower);
/// Follower i's output y = (psi, beta) from the two frames (eq. 3), if both halves are there.
std::optional<core::Output> output_of(const Frame& leader, const Frame& follower, int i);

}  // namespace formation::estimator
