#include "formation/loop/camera.h"

#include <cassert>
#include <cmath>

#include "formation/core/angles.h"

namespace formation::loop {

CameraNoise CameraNoise::from_variances(double psi_var, double beta_var) {
  assert(psi_var >= 0.0 && beta_var >= 0.0);
  return {std::sqrt(psi_var), std::sqrt(beta_var / 2.0)};
}

GeometricCamera::GeometricCamera(double d, const CameraNoise& noise, std::uint64_t seed, std::uint32_t trial)
    : d_(d), noise_(noise), seed_(seed), trial_(trial) {
  assert(d > 0.0 && noise.psi_sd >= 0.0 && noise.half_beta_sd >= 0.0);
}

core::NoiseKey GeometricCamera::key(std::uint32_t j, std::uint64_t k, core::NoiseStream s) const {
  core::NoiseKey key;
  key.seed = seed_;
  key.trial = trial_;
  key.robot = j;
  key.step = k;
  key.stream = s;
  return key;
}

LeaderSighting GeometricCamera::leader_sees(const core::Pose& leader, const core::Pose& follower, std::uint32_t j,
                                            std::uint64_t k) const {
  return leader_sees(core::true_view(leader, follower, d_), j, k);
}

double GeometricCamera::follower_sees(const core::Pose& follower, const core::Pose& leader, std::uint32_t j,
                                      std::uint64_t k) const {
  return follower_sees(core::true_view(leader, follower, d_), j, k);
}

LeaderSighting GeometricCamera::leader_sees(const core::TrueView& view, std::uint32_t j, std::uint64_t k) const {
  const auto [n_psi, n_xi] = core::keyed_normal_pair(key(j, k, core::NoiseStream::kLeaderCamera));
  return {core::wrap_angle(view.state(1) + noise_.psi_sd * n_psi), core::wrap_angle(view.xi + noise_.half_beta_sd * n_xi)};
}

double GeometricCamera::follower_sees(const core::TrueView& view, std::uint32_t j, std::uint64_t k) const {
  const double n = core::keyed_normal(key(j, k, core::NoiseStream::kFollowerCamera));
  return core::wrap_angle(view.eta + noise_.half_beta_sd * n);
}

}  // namespace formation::loop
