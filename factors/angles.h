// Angle wrapping and scalar-part helpers shared by every functor.

#ifndef FGS_FACTORS_ANGLES_H_
#define FGS_FACTORS_ANGLES_H_

#include <cmath>

#include "ceres/jet.h"

namespace fgs {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2.0 * kPi;

// The value of a scalar without its derivative part.
inline double ScalarPart(double x) { return x; }
template <typename T, int N>
inline double ScalarPart(const ceres::Jet<T, N>& x) {
  return ScalarPart(x.a);
}

// Wraps an angle to (-pi, pi]. The shift is a piecewise-constant multiple of
// 2 pi, so the derivative passes through unchanged.
template <typename T>
T WrapAngle(const T& angle) {
  const double value = ScalarPart(angle);
  if (!std::isfinite(value)) return angle;
  const double turns = std::ceil((value - kPi) / kTwoPi);
  return angle - T(kTwoPi * turns);
}

}  // namespace fgs

#endif  // FGS_FACTORS_ANGLES_H_
