#pragma once
// A robot's base: what it does with the velocity its executor applies. Pure
// rule, no clock: the caller gives the control step.

#include <Eigen/Core>
#include <cstddef>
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

/// The paper's process model (15) taken literally (docs/model.md, "Process
/// noise"): over control period k follower j's true state is pushed by
/// Tc z_k, z_k ~ N(0, scale Q) independent per period, drawn from the keyed
/// generator (seed, trial, j, k, kStateNoise). A world for studying the paper's
/// claims, not a robot: no base knows its state relative to the leader, so only
/// `formation sim` has it (`--paper-state-noise`), never the executors.
class StateNoise {
 public:
  /// q: the filter's Q [rho m^2/s^2, psi and beta rad^2/s^2], diagonal used;
  /// scale >= 0 (zero: no push); tc > 0 [s]; follower >= 1.
  StateNoise(const Eigen::Matrix3d& q, double scale, double tc, std::uint64_t seed, std::uint32_t trial,
             std::uint32_t follower);
  /// s + Tc z_k (angles not wrapped: the caller maps the state to poses).
  core::State pushed(std::size_t k, const core::State& s) const;
  bool pushes() const { return (sd_.array() > 0.0).any(); }

 private:
  Eigen::Vector3d sd_;  ///< Tc sqrt(scale Q_ii): the per-period standard deviations
  std::uint64_t seed_;
  std::uint32_t trial_, follower_;
};

}  // namespace formation::loop
