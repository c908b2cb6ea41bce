#include "intake.h"

#include <cmath>

#include "formation/core/angles.h"

namespace formation::estimator {

FrameIntake read_frame(const msg::Observations& o, std::uint32_t topic_robot) {
  FrameIntake in;
  if (o.robot() != topic_robot || o.header().source() != o.robot()) return in;
  in.valid = true;
  for (const auto& a : o.angles()) {
    if (!a.seen()) continue;
    if (!std::isfinite(a.angle()) || std::abs(a.angle()) > core::kPi + 1e-9) {
      ++in.rejected;
      continue;
    }
    in.angles[a.target()] = a.angle();
  }
  return in;
}

std::optional<std::pair<double, double>> leader_half(const Frame& leader, int follower) {
  auto xi = leader.find(core::body_id(follower)), psi = leader.find(core::marker_id(follower));
  if (xi == leader.end() || psi == leader.end()) return std::nullopt;
  return std::make_pair(psi->second, xi->second);
}

std::optional<double> follower_half(const Frame& follower) {
  auto eta = follower.find(core::body_id(0));
  if (eta == follower.end()) return std::nullopt;
  return eta->second;
}

std::optional<core::Output> output_of(const Frame& leader, const Frame& follower, int i) {
  const auto l = leader_half(leader, i);
  const auto f = follower_half(follower);
  if (!l || !f) return std::nullopt;
  return core::output_from_view_angles(l->first, l->second, *f);
}

}  // namespace formation::estimator
