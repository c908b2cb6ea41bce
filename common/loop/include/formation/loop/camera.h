#pragma once
// The geometric camera model (docs/model.md, "Measurements"): the view-angles a
// panoramic camera reports of the other robots, with white Gaussian noise drawn
// from keyed draws (core::keyed_noise). One model for `formation sim` and the
// vision service's geometric source, so a seed means the same angles in both.

#include <cstdint>

#include "formation/core/keyed_noise.h"
#include "formation/core/model.h"

namespace formation::loop {

/// Standard deviations of the view-angle noise [rad].
struct CameraNoise {
  double psi_sd = 0.0;        ///< of psi_j (the leader's view of follower j's marker)
  double half_beta_sd = 0.0;  ///< of xi_j and of eta_j: beta = -xi + eta + pi carries both halves
  /// From the scenario's variances [rad^2]: var(psi) and var(beta), beta's split evenly.
  static CameraNoise from_variances(double psi_var, double beta_var);
};

/// Follower j as the leader's camera sees it at one step [rad, leader's frame].
struct LeaderSighting {
  double psi;  ///< view-angle of j's marker P_j
  double xi;   ///< view-angle of j's centre C_j
};

class GeometricCamera {
 public:
  /// d > 0: the marker's offset [m]; seed, trial: the noise's key.
  GeometricCamera(double d, const CameraNoise& noise, std::uint64_t seed, std::uint32_t trial = 0);

  /// Follower j (>= 1) as the leader's camera sees it at control step k.
  LeaderSighting leader_sees(const core::Pose& leader, const core::Pose& follower, std::uint32_t j,
                             std::uint64_t k) const;
  /// eta_j: the leader's centre as follower j's camera sees it at step k [rad, j's frame].
  double follower_sees(const core::Pose& follower, const core::Pose& leader, std::uint32_t j, std::uint64_t k) const;
  /// The same from the true view (core::true_view with this camera's d), for
  /// a caller that needs the true state as well: the geometry once.
  LeaderSighting leader_sees(const core::TrueView& view, std::uint32_t j, std::uint64_t k) const;
  double follower_sees(const core::TrueView& view, std::uint32_t j, std::uint64_t k) const;

 private:
  core::NoiseKey key(std::uint32_t j, std::uint64_t k, core::NoiseStream s) const;

  double d_;
  CameraNoise noise_;
  std::uint64_t seed_;
  std::uint32_t trial_;
};

}  // namespace formation::loop
