#include "formation/loop/plant.h"

#include <cassert>
#include <cmath>

#include "formation/core/keyed_noise.h"

namespace formation::loop {

WheelSlip::WheelSlip(const Eigen::Vector2d& sd, std::uint64_t seed, std::uint32_t trial, std::uint32_t robot)
    : sd_(sd), seed_(seed), trial_(trial), robot_(robot) {
  assert(sd(0) >= 0.0 && sd(1) >= 0.0);
}

core::Velocity WheelSlip::moved(std::size_t k, const core::Velocity& u) const {
  if (!slips()) return u;
  const auto [a, b] = core::keyed_normal_pair({seed_, trial_, robot_, k, core::NoiseStream::kPlant});
  return u + core::Velocity(sd_(0) * a, sd_(1) * b);
}

StateNoise::StateNoise(const Eigen::Matrix3d& q, double scale, double tc, std::uint64_t seed, std::uint32_t trial,
                       std::uint32_t follower)
    : seed_(seed), trial_(trial), follower_(follower) {
  assert(scale >= 0.0 && tc > 0.0 && follower >= 1);
  assert((q.diagonal().array() >= 0.0).all());
  sd_ = tc * (scale * q.diagonal()).cwiseSqrt();
}

core::State StateNoise::pushed(std::size_t k, const core::State& s) const {
  if (!pushes()) return s;
  core::NoiseKey key{seed_, trial_, follower_, k, core::NoiseStream::kStateNoise};
  const auto [a, b] = core::keyed_normal_pair(key);
  key.index = 1;  // the third draw of the period
  const double c = core::keyed_normal(key);
  return s + core::State(sd_(0) * a, sd_(1) * b, sd_(2) * c);
}

}  // namespace formation::loop
