#include "formation/loop/plant.h"

#include <cassert>

#include "formation/core/keyed_noise.h"

namespace formation::loop {

WheelSlip::WheelSlip(const Eigen::Vector2d& sd, std::uint64_t seed, std::uint32_t trial, std::uint32_t robot)
    : sd_(sd), seed_(seed), trial_(trial), robot_(robot) {
  assert(sd(0) >= 0.0 && sd(1) >= 0.0);
}

core::Velocity WheelSlip::moved(std::size_t k, const core::Velocity& u) const {
  if (!slips()) return u;
  core::NoiseKey key;
  key.seed = seed_;
  key.trial = trial_;
  key.robot = robot_;
  key.step = k;
  key.stream = core::NoiseStream::kPlant;
  const auto [a, b] = core::keyed_normal_pair(key);
  return u + core::Velocity(sd_(0) * a, sd_(1) * b);
}

}  // namespace formation::loop
