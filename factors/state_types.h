// The two kinematic state types and the quantities that measurement models
// read from them.
//
//   cv (constant velocity):  x = [p1 p2 v1 v2]
//   ct (coordinated turn):   x = [p1 p2 v phi omega]
//                            (speed, heading, turn rate)
//
// Measurement models are written against these accessors, once, and are
// instantiated for every state type they are valid for.

#ifndef FGS_FACTORS_STATE_TYPES_H_
#define FGS_FACTORS_STATE_TYPES_H_

#include <cmath>

namespace fgs {

enum class StateType { kCv, kCt };

// Returns sqrt(a^2 + b^2) with a finite derivative everywhere: at the origin,
// where the norm is not differentiable, the derivative is taken as zero
// rather than NaN.
template <typename T>
T SafeHypot(const T& a, const T& b) {
  using std::sqrt;
  const T r2 = a * a + b * b;
  if (!(r2 > T(0.0))) return T(0.0) * a;
  return sqrt(r2);
}

struct CvState {
  static constexpr int kDim = 4;
  static constexpr StateType kType = StateType::kCv;
  static constexpr bool kHasHeading = false;
  // Which components are angles (wrapped when differenced).
  static constexpr bool kIsAngle[kDim] = {false, false, false, false};

  template <typename T>
  static void Velocity(const T* x, T* v) {
    v[0] = x[2];
    v[1] = x[3];
  }
  template <typename T>
  static T Speed(const T* x) {
    return SafeHypot(x[2], x[3]);
  }
};

struct CtState {
  static constexpr int kDim = 5;
  static constexpr StateType kType = StateType::kCt;
  static constexpr bool kHasHeading = true;
  static constexpr bool kIsAngle[kDim] = {false, false, false, true, false};

  template <typename T>
  static void Velocity(const T* x, T* v) {
    using std::cos;
    using std::sin;
    v[0] = x[2] * cos(x[3]);
    v[1] = x[2] * sin(x[3]);
  }
  template <typename T>
  static T Speed(const T* x) {
    return x[2];
  }
  template <typename T>
  static T Heading(const T* x) {
    return x[3];
  }
  template <typename T>
  static T TurnRate(const T* x) {
    return x[4];
  }
};

inline int StateDim(StateType type) {
  return type == StateType::kCv ? CvState::kDim : CtState::kDim;
}
inline const char* StateTypeName(StateType type) {
  return type == StateType::kCv ? "cv" : "ct";
}
// True if component i of a state of this type is an angle.
inline bool StateIsAngle(StateType type, int i) {
  return type == StateType::kCt && CtState::kIsAngle[i];
}

}  // namespace fgs

#endif  // FGS_FACTORS_STATE_TYPES_H_
