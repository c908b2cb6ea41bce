#include "formation/core/controller.h"

#include <cassert>
#include <cmath>

#include "formation/core/angles.h"

namespace formation::core {

std::optional<std::string> ControllerConfig::validate() const {
  if (!(d > 0.0) || !std::isfinite(d))
    return "d must be > 0 for the feedback-linearising law (H(s) is singular at d = 0, Remark 2)";
  if (!(k1 > 0.0) || !std::isfinite(k1)) return "k1 must be > 0";
  if (!(k2 > 0.0) || !std::isfinite(k2)) return "k2 must be > 0";
  return std::nullopt;
}

FormationController::FormationController(const ControllerConfig& config) : config_(config) {
  assert(!config.validate());
}

Velocity FormationController::command(const State& s, const Setpoint& des,
                                      const Setpoint& des_rate, const Velocity& ul) const {
  assert(s(0) > 0.0);
  const double d = config_.d, rho = s(0), psi = s(1), gamma = s(2) + s(1);
  const double cg = std::cos(gamma), sg = std::sin(gamma);
  const Eigen::Vector2d err(rho - des(0), wrap_angle(psi - des(1)));
  const Eigen::Vector2d p = des_rate - Eigen::Vector2d(config_.k1 * err(0), config_.k2 * err(1));
  // F(s) u_L = (-cos(psi) vL, sin(psi)/rho vL - wL).
  const Eigen::Vector2d fu(-std::cos(psi) * ul(0), std::sin(psi) / rho * ul(0) - ul(1));
  const Eigen::Vector2d w = p - fu;
  // H^-1 = [cos g, -rho sin g; sin g / d, rho cos g / d] (det H = d / rho).
  return {cg * w(0) - rho * sg * w(1), (sg * w(0) + rho * cg * w(1)) / d};
}

}  // namespace formation::core
