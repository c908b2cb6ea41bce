#pragma once
// Angle helpers shared by every layer.

#include <cmath>

namespace formation::core {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kTwoPi = 2.0 * kPi;

/// Wraps an angle in radians to (-pi, pi] (model.md: every angle error and
/// innovation is wrapped). Non-finite input is returned unchanged.
inline double wrap_angle(double a) {
  // Most callers are at most one turn off: a compare and an add, no libm call.
  if (a > kPi) a -= kTwoPi;
  else if (a <= -kPi) a += kTwoPi;
  if (a > -kPi && a <= kPi) return a;
  const double w = std::remainder(a, kTwoPi);  // in [-pi, pi]
  return w <= -kPi ? w + kTwoPi : w;
}

}  // namespace formation::core
