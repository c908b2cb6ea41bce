#include "formation/loop/liveness.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

namespace formation::loop {

Liveness::Liveness(std::size_t followers, double lost_timeout, double start)
    : timeout_(lost_timeout),
      last_frame_(followers + 1, start),
      last_pose_(followers + 1, -std::numeric_limits<double>::infinity()),
      last_pose_step_(followers + 1, 0) {
  assert(lost_timeout > 0.0);
}

bool Liveness::frame(std::uint32_t camera, double t) {
  const bool was_silent = t - last_frame_[camera] > timeout_;
  last_frame_[camera] = t;
  return was_silent;
}

void Liveness::pose(std::uint32_t robot, std::size_t step, double t) {
  last_pose_[robot] = t;
  last_pose_step_[robot] = std::max(last_pose_step_[robot], step);
}

void Liveness::started(double t) {
  for (double& f : last_frame_) f = std::max(f, t);
  if (last_input_) last_input_ = std::max(*last_input_, t);
}

void Liveness::watch_leader_input(const HoldTimeouts& holds, double start) {
  assert(!holds.leader_input || *holds.leader_input > 0.0);
  assert(!holds.leader_camera || *holds.leader_camera > 0.0);
  last_input_ = start;
  holds_ = holds;
}

void Liveness::leader_input(double t) {
  if (last_input_) last_input_ = t;
}

Silence Liveness::of(std::size_t j, double now) const {
  if (stood_from(static_cast<std::uint32_t>(j), now)) return Silence::kExecutor;
  if (stood_from(0, now)) return Silence::kLeaderExecutor;
  if (now - last_frame_[0] > timeout_ || now - last_frame_[j] > timeout_) return Silence::kCamera;
  if (last_input_ && now - *last_input_ > timeout_) return Silence::kLeaderInput;
  return Silence::kNone;
}

Silence Liveness::held_by(double now) const {
  if (!last_input_) return Silence::kNone;  // not watched: centralized, or the leader's host
  // As core::CommandWatchdog: by more than a nanosecond, so that times computed
  // as k Tc compare as the periods they count.
  auto silent = [now](double last, const std::optional<double>& limit) { return limit && now - last > *limit + 1e-9; };
  if (silent(last_frame_[0], holds_.leader_camera)) return Silence::kLeaderCamera;
  if (silent(*last_input_, holds_.leader_input)) return Silence::kLeaderInput;
  return Silence::kNone;
}

std::optional<std::size_t> Liveness::stood_from(std::uint32_t robot, double now) const {
  if (!std::isfinite(last_pose_[robot]) || !(now - last_pose_[robot] > timeout_)) return std::nullopt;
  return last_pose_step_[robot] + 1;
}

}  // namespace formation::loop
