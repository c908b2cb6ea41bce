#pragma once
// Input-state feedback-linearising formation controller, Eq. (17)-(22).

#include <Eigen/Core>
#include <optional>
#include <string>

#include "formation/core/model.h"

namespace formation::core {

/// Desired reduced state s_r = (rho [m], psi [rad]) (Eq. 17, 20).
using Setpoint = Eigen::Vector2d;

struct ControllerConfig {
  double d = 0.1;   ///< marker offset [m]; d = 0 makes H singular (Remark 2)
  double k1 = 1.0;  ///< rho gain [1/s], > 0
  double k2 = 1.0;  ///< psi gain [1/s], > 0

  /// Why this configuration cannot run the law (19), or nothing when it can.
  std::optional<std::string> validate() const;
};

/// u_F = H^-1(s) (p - F(s) u_L), p = s_r_des' - K (s_r - s_r_des), Eq. (19)-(20),
/// with the psi error wrapped. H and F are the upper-left and upper-right 2x2
/// blocks of G(s); det H = d / rho.
class FormationController {
 public:
  /// config must validate(); asserted.
  explicit FormationController(const ControllerConfig& config);

  /// s: the (estimated) state, rho > 0; desired, desired_rate: s_r_des and its
  /// time derivative; u_l: leader input. Returns (v_F [m/s], omega_F [rad/s]).
  Velocity command(const State& s, const Setpoint& desired, const Setpoint& desired_rate,
                   const Velocity& u_l) const;

  /// The same with g = input_matrix(s, d) already computed.
  Velocity command(const State& s, const InputMatrix& g, const Setpoint& desired,
                   const Setpoint& desired_rate, const Velocity& u_l) const;

  const ControllerConfig& config() const { return config_; }

 private:
  ControllerConfig config_;
};

}  // namespace formation::core
