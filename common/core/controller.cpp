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
  return command(s, input_matrix(s, config_.d), des, des_rate, ul);
}

Velocity FormationController::command(const State& s, const InputMatrix& g, const Setpoint& des,
                                      const Setpoint& des_rate, const Velocity& ul) const {
  assert(s(0) > 0.0);
  const Eigen::Vector2d err(s(0) - des(0), wrap_angle(s(1) - des(1)));
  const Eigen::Vector2d p = des_rate - Eigen::Vector2d(config_.k1 * err(0), config_.k2 * err(1));
  // H, F: upper-left and upper-right 2x2 blocks of G (Eq. 17); det H = d / rho > 0.
  const Eigen::Matrix2d h = g.topLeftCorner<2, 2>();
  const Eigen::Vector2d w = p - g.topRightCorner<2, 2>() * ul;
  const double det = h(0, 0) * h(1, 1) - h(0, 1) * h(1, 0);
  return Velocity(h(1, 1) * w(0) - h(0, 1) * w(1), -h(1, 0) * w(0) + h(0, 0) * w(1)) / det;
}

}  // namespace formation::core
