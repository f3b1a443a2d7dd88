// The state types and their continuous-time motion, each written once as a
// struct (the motion registry, motion_registry.h, lists them):
//
//   cv (constant velocity):  x = [p1 p2 v1 v2]
//     dp/dt = v,  dv/dt = w,  w white, density q per axis.
//   ct (coordinated turn):   x = [p1 p2 v phi omega]  (speed, heading, turn
//   rate)
//     dp/dt = v [cos phi, sin phi],  dphi/dt = omega,
//     dv/dt = w_v,  domega/dt = w_omega,  white, densities q_speed,
//     q_turn_rate.
//
// A state type is a struct with
//   kName, kDim, kIsAngle[i], kHasHeading   what the setup and the outputs see
//   kNoiseNames[]                           the `motion:` keys of a setup
//   Speed, Velocity (and Heading, TurnRate) what measurement models read
//   Propagate(x, dt, out)                   the mean motion over dt (either
//                                           sign), for rows that share a
//                                           state up to the share tolerance
//                                           away (at most 0.5 s)
//   FromPositionVelocity(p, v, x)           a state at rest in the rest
//   AlongTrackQ(noise)                      the density of the speed's noise
//   kShareNearbyRows                        rows may share a state within a
//                                           tolerance of their own (see
//                                           problems/factor_graph.h)
//   ProcessStd(noise, what, dt)             the std the motion noise gives
//                                           a position, velocity, heading or
//                                           turn rate over dt (0: not a
//                                           quantity of this state)
//   SimulateStep(noise, h, draw, x)         one exact step of the process
//   kIsDriven[i]                            component i is a random walk of
//                                           the process noise (the
//                                           simulator's --reversion_time
//                                           pulls these to the prior's mean)
// and its motion factor (cv_motion_factor.h, ct_motion_factor.h), made by
// CreateMotionCost. Every state begins with the position [p1 p2].

#ifndef FGS_FACTORS_STATE_TYPES_H_
#define FGS_FACTORS_STATE_TYPES_H_

#include <cmath>

#include "factors/observables.h"

namespace ceres {
class CostFunction;
}

namespace fgs {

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
  static constexpr const char* kName = "cv";
  static constexpr int kDim = 4;
  // Linear: states any distance apart are exact and harmless.
  static constexpr bool kShareNearbyRows = false;
  static constexpr bool kHasHeading = false;
  static constexpr bool kIsAngle[kDim] = {false, false, false, false};
  static constexpr bool kIsDriven[kDim] = {false, false, true, true};
  static constexpr int kNumNoise = 1;
  static constexpr const char* kNoiseNames[kNumNoise] = {"q"};

  template <typename T>
  static void Velocity(const T* x, T* v) {
    v[0] = x[2];
    v[1] = x[3];
  }
  template <typename T>
  static T Speed(const T* x) {
    return SafeHypot(x[2], x[3]);
  }
  template <typename T>
  static void Propagate(const T* x, double dt, T* out) {
    out[0] = x[0] + T(dt) * x[2];
    out[1] = x[1] + T(dt) * x[3];
    out[2] = x[2];
    out[3] = x[3];
  }
  static void FromPositionVelocity(const double* p, const double* v,
                                   double* x) {
    x[0] = p[0];
    x[1] = p[1];
    x[2] = v[0];
    x[3] = v[1];
  }
  static double AlongTrackQ(const double* noise) { return noise[0]; }
  static double ProcessStd(const double* noise, Observes what, double dt) {
    if (what == Observes::kPosition)
      return std::sqrt(noise[0] * dt * dt * dt / 3);
    if (what == Observes::kVelocity) return std::sqrt(noise[0] * dt);
    return 0.0;
  }
  // The motion factor over dt > 0 (cv_motion_factor.h); the caller owns it.
  static ceres::CostFunction* CreateMotionCost(double dt, const double* noise);
  // Exact: x <- F x + w, w ~ N(0, Q(h)) (cv_motion_factor.h).
  template <class Draw>
  static void SimulateStep(const double* noise, double h, Draw& draw,
                           double* x) {
    const double q = noise[0];
    // Q per axis is q [[h^3/3, h^2/2], [h^2/2, h]]: its Cholesky factor.
    const double l11 = std::sqrt(q * h * h * h / 3.0);
    const double l21 = q * h * h / 2.0 / l11;
    const double l22 = std::sqrt(q * h - l21 * l21);
    for (int axis = 0; axis < 2; ++axis) {
      const double n1 = draw(), n2 = draw();
      x[axis] += h * x[axis + 2] + l11 * n1;
      x[axis + 2] += l21 * n1 + l22 * n2;
    }
  }
};

struct CtState {
  static constexpr const char* kName = "ct";
  static constexpr int kDim = 5;
  // The factor's lateral spread at rest falls as dt^3 and couples speed and
  // heading bilinearly: two states tens of milliseconds apart at rest make
  // the cost non-convex there.
  static constexpr bool kShareNearbyRows = true;
  static constexpr bool kHasHeading = true;
  static constexpr bool kIsAngle[kDim] = {false, false, false, true, false};
  static constexpr bool kIsDriven[kDim] = {false, false, true, false, true};
  static constexpr int kNumNoise = 2;
  static constexpr const char* kNoiseNames[kNumNoise] = {"q_speed",
                                                         "q_turn_rate"};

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
  // The constant-speed, constant-turn-rate arc to second order in dt (the
  // chord along the mid-interval heading): exact enough for the offsets of
  // a fraction of a millisecond it is used for.
  template <typename T>
  static void Propagate(const T* x, double dt, T* out) {
    using std::cos;
    using std::sin;
    const T mid = x[3] + T(0.5 * dt) * x[4];
    out[0] = x[0] + T(dt) * x[2] * cos(mid);
    out[1] = x[1] + T(dt) * x[2] * sin(mid);
    out[2] = x[2];
    out[3] = x[3] + T(dt) * x[4];
    out[4] = x[4];
  }
  static void FromPositionVelocity(const double* p, const double* v,
                                   double* x) {
    x[0] = p[0];
    x[1] = p[1];
    x[2] = std::hypot(v[0], v[1]);
    x[3] = x[2] > 0.0 ? std::atan2(v[1], v[0]) : 0.0;
    x[4] = 0.0;
  }
  static double AlongTrackQ(const double* noise) { return noise[0]; }
  static double ProcessStd(const double* noise, Observes what, double dt) {
    switch (what) {
      case Observes::kPosition:
        return std::sqrt(noise[0] * dt * dt * dt / 3);
      case Observes::kVelocity:
        return std::sqrt(noise[0] * dt);
      case Observes::kHeading:
        return std::sqrt(noise[1] * dt * dt * dt / 3);
      case Observes::kTurnRate:
        return std::sqrt(noise[1] * dt);
      default:
        return 0.0;
    }
  }
  // The motion factor over dt > 0 (ct_motion_factor.h); the caller owns it.
  static ceres::CostFunction* CreateMotionCost(double dt, const double* noise);
  // Exact Wiener increments of v and of the integrated Wiener process
  // (phi, omega); the position by the trapezoid of the step's end
  // velocities. x[3] is left unwrapped (the caller wraps what it reports).
  template <class Draw>
  static void SimulateStep(const double* noise, double h, Draw& draw,
                           double* x) {
    const double v_a = x[2], phi_a = x[3];
    x[2] += std::sqrt(noise[0] * h) * draw();
    const double l11 = std::sqrt(noise[1] * h * h * h / 3.0);
    const double l21 = noise[1] * h * h / 2.0 / l11;
    const double l22 = std::sqrt(noise[1] * h - l21 * l21);
    const double n1 = draw(), n2 = draw();
    x[3] += x[4] * h + l11 * n1;
    x[4] += l21 * n1 + l22 * n2;
    x[0] += 0.5 * h * (v_a * std::cos(phi_a) + x[2] * std::cos(x[3]));
    x[1] += 0.5 * h * (v_a * std::sin(phi_a) + x[2] * std::sin(x[3]));
  }
};

}  // namespace fgs

#endif  // FGS_FACTORS_STATE_TYPES_H_
