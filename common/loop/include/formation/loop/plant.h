#pragma once
// A robot's base: what it does with the velocity its executor applies. Pure
// rule, no clock: the caller gives the control step.

#include <Eigen/Core>
#include <cstdint>

#include "formation/core/model.h"

namespace formation::loop {

/// Wheel slip (docs/model.md, "Process noise"): over control period k the
/// robot moves with u + w_k, w_k ~ N(0, diag(sd_v^2, sd_omega^2)) independent
/// per period, drawn from the keyed generator (seed, trial, robot, k, kPlant),
/// so `formation sim` and the executors of `formation run` (trial 0) move a
/// robot alike for one seed. Its odometry does not see w_k: an executor reports
/// u as what it applied.
class WheelSlip {
 public:
  /// sd = (v [m/s], omega [rad/s]), each >= 0 (zero: no slip, u itself).
  WheelSlip(const Eigen::Vector2d& sd, std::uint64_t seed, std::uint32_t trial, std::uint32_t robot);
  /// The velocity the robot moves with over period k when u is applied.
  core::Velocity moved(std::size_t k, const core::Velocity& u) const;
  bool slips() const { return sd_(0) > 0.0 || sd_(1) > 0.0; }

 private:
  Eigen::Vector2d sd_;
  std::uint64_t seed_;
  std::uint32_t trial_, robot_;
};

}  // namespace formation::loop
