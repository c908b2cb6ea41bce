#include "intake.h"

#include <algorithm>
#include <cmath>
#include <limits>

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

std::size_t put_moved(core::DelayAwareEkf& filter, const std::vector<MovedReport>& follower,
                      const std::vector<MovedReport>& leader) {
  std::size_t revised = 0, a = 0, b = 0;
  constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
  while (a < follower.size() || b < leader.size()) {
    const std::size_t m = std::min(a < follower.size() ? follower[a].step : kNone, b < leader.size() ? leader[b].step : kNone);
    std::optional<core::Velocity> uf, ul;
    if (a < follower.size() && follower[a].step == m) uf = follower[a++].u;
    if (b < leader.size() && leader[b].step == m) ul = leader[b++].u;
    revised += filter.revise_applied(m, uf, ul) == core::DelayAwareEkf::Revision::kRevised;
  }
  return revised;
}

}  // namespace formation::estimator
