// The measurement functions h(x) of every sensor type, each written once as a
// template over the scalar type and the state type.
//
// A model is a small struct:
//   kName          the sensor type as it is spelled in a setup file
//   kDim           the number of values a log row carries
//   kNumStates     1, or 2 for the integrated types, whose h spans an interval
//   kNeedsHeading  true if h reads the heading or turn rate (ct states only)
//   kAllowsScale   true if a scale error y = (1 + k) h(x) + s may be set
//   kIntegrated    true if the bias is a rate: y = (1 + k) h + s dt
//   kObserves      what a row's value follows of the state (its position,
//                  velocity, heading or turn rate), for how far in time a
//                  row may share a state (problems/factor_graph.h); kOther
//                  for a value whose error in metres is not known (bearing)
//   kIntegral      what an integrated type integrates over its interval
//                  (the simulator integrates it exactly; for the speed the
//                  speed bridge's spread q dt^3 / 12 joins the variance)
//   kIsAngle[i]    true if component i is an angle (its residual is wrapped)
//   InvertPosition(y, context, p)
//                  optional: the position a row gives on its own (y with its
//                  bias and scale removed), for the filter's start
//   Predict<State>(x, context, h)
//                  x[0] the state at the row's time, or for two-state models
//                  x[0] the state at this sensor's previous row and x[1] the
//                  state at this row (each already moved to the row's own
//                  time when the row shares a state a little apart: see
//                  SensorContext::offset).
//
// Bias, scale, whitening, angle wrapping and the Ceres plumbing are added by
// the one generic MeasurementFactor (measurement_factor.h); adding a sensor
// type is a struct here and a line in sensor_registry.cc.

#ifndef FGS_FACTORS_MEASUREMENT_MODELS_H_
#define FGS_FACTORS_MEASUREMENT_MODELS_H_

#include <cmath>

#include "factors/angles.h"
#include "factors/observables.h"
#include "factors/state_types.h"

namespace fgs {

// What a model may need besides the state: the sensor's known position and,
// for two-state models, the length of the interval. offset[i] is the row's
// (or the interval start's) time minus the time of the state it is tied to:
// rows closer than the graph's time resolution to a state share it, and are
// predicted from it by the motion model's mean over the offset.

struct SensorContext {
  double position[2] = {0.0, 0.0};
  double dt = 0.0;
  double offset[2] = {0.0, 0.0};
};

// atan2 with a finite derivative everywhere: at d = 0 the bearing is
// undefined, and both the value and the derivative are taken as zero.
template <typename T>
T SafeAtan2(const T& y, const T& x) {
  using std::atan2;
  if (!(x * x + y * y > T(0.0))) return T(0.0) * x;
  return atan2(y, x);
}

// GNSS position:  h(x) = [p1, p2].  Linear, H = [I 0].
struct GnssPositionModel {
  static constexpr const char* kName = "gnss_position";
  static constexpr int kDim = 2;
  static constexpr int kNumStates = 1;
  static constexpr bool kNeedsHeading = false;
  static constexpr bool kAllowsScale = false;
  static constexpr bool kIntegrated = false;
  static constexpr Integral kIntegral = Integral::kNone;
  static constexpr Observes kObserves = Observes::kPosition;
  static constexpr bool kIsAngle[kDim] = {false, false};
  template <class State, typename T>
  static void Predict(const T* const* x, const SensorContext&, T* h) {
    h[0] = x[0][0];
    h[1] = x[0][1];
  }
  static bool InvertPosition(const double* y, const SensorContext&, double* p) {
    p[0] = y[0];
    p[1] = y[1];
    return true;
  }
};

// Gyroscope yaw rate:  h(x) = omega.
struct YawRateModel {
  static constexpr const char* kName = "yaw_rate";
  static constexpr int kDim = 1;
  static constexpr int kNumStates = 1;
  static constexpr bool kNeedsHeading = true;
  static constexpr bool kAllowsScale = true;
  static constexpr bool kIntegrated = false;
  static constexpr Integral kIntegral = Integral::kNone;
  static constexpr Observes kObserves = Observes::kTurnRate;
  static constexpr bool kIsAngle[kDim] = {false};
  template <class State, typename T>
  static void Predict(const T* const* x, const SensorContext&, T* h) {
    h[0] = State::TurnRate(x[0]);
  }
};

// Radar range and bearing from a sensor at p_s, with d = p - p_s:
//   h(x) = [ |d|, atan2(d2, d1) ].   The bearing is wrapped.
struct RangeBearingModel {
  static constexpr const char* kName = "range_bearing";
  static constexpr int kDim = 2;
  static constexpr int kNumStates = 1;
  static constexpr bool kNeedsHeading = false;
  static constexpr bool kAllowsScale = false;
  static constexpr bool kIntegrated = false;
  static constexpr Integral kIntegral = Integral::kNone;
  static constexpr Observes kObserves = Observes::kOther;
  static constexpr bool kIsAngle[kDim] = {false, true};
  template <class State, typename T>
  static void Predict(const T* const* x, const SensorContext& c, T* h) {
    const T d1 = x[0][0] - T(c.position[0]);
    const T d2 = x[0][1] - T(c.position[1]);
    h[0] = SafeHypot(d1, d2);
    h[1] = SafeAtan2(d2, d1);
  }
  static bool InvertPosition(const double* y, const SensorContext& c,
                             double* p) {
    if (!(y[0] >= 0.0)) return false;
    p[0] = c.position[0] + y[0] * std::cos(y[1]);
    p[1] = c.position[1] + y[0] * std::sin(y[1]);
    return true;
  }
};

// Range from a sensor (beacon, radar) at a known p_s:  h(x) = |p - p_s|.
struct RangeModel {
  static constexpr const char* kName = "range";
  static constexpr int kDim = 1;
  static constexpr int kNumStates = 1;
  static constexpr bool kNeedsHeading = false;
  static constexpr bool kAllowsScale = true;
  static constexpr bool kIntegrated = false;
  static constexpr Integral kIntegral = Integral::kNone;
  static constexpr Observes kObserves = Observes::kPosition;
  static constexpr bool kIsAngle[kDim] = {false};
  template <class State, typename T>
  static void Predict(const T* const* x, const SensorContext& c, T* h) {
    h[0] = SafeHypot(x[0][0] - T(c.position[0]), x[0][1] - T(c.position[1]));
  }
};

// Bearing from a sensor at p_s:  h(x) = atan2(d2, d1), d = p - p_s.  Wrapped.
struct BearingModel {
  static constexpr const char* kName = "bearing";
  static constexpr int kDim = 1;
  static constexpr int kNumStates = 1;
  static constexpr bool kNeedsHeading = false;
  static constexpr bool kAllowsScale = false;
  static constexpr bool kIntegrated = false;
  static constexpr Integral kIntegral = Integral::kNone;
  static constexpr Observes kObserves = Observes::kOther;
  static constexpr bool kIsAngle[kDim] = {true};
  template <class State, typename T>
  static void Predict(const T* const* x, const SensorContext& c, T* h) {
    h[0] = SafeAtan2(x[0][1] - T(c.position[1]), x[0][0] - T(c.position[0]));
  }
};

// Wheel-encoder speed:  h(x) = |v| for cv,  h(x) = v for ct.
struct SpeedModel {
  static constexpr const char* kName = "speed";
  static constexpr int kDim = 1;
  static constexpr int kNumStates = 1;
  static constexpr bool kNeedsHeading = false;
  static constexpr bool kAllowsScale = true;
  static constexpr bool kIntegrated = false;
  static constexpr Integral kIntegral = Integral::kNone;
  static constexpr Observes kObserves = Observes::kVelocity;
  static constexpr bool kIsAngle[kDim] = {false};
  template <class State, typename T>
  static void Predict(const T* const* x, const SensorContext&, T* h) {
    h[0] = State::Speed(x[0]);
  }
};

// Wheel-encoder distance over the interval [t_a, t_b] since this sensor's
// previous row, as the trapezoidal integral of the speed:
//   h(x_a, x_b) = (speed(x_a) + speed(x_b)) dt / 2,   dt = t_b - t_a.
// Under both motion models the speed is driven by white noise, so given the
// end points its mean path is the straight line between them (a Brownian
// bridge) and this is the exact conditional mean. The bridge's spread adds
// q dt^3 / 12 to the measurement variance (problems/factor_graph.cc).
struct DistanceModel {
  static constexpr const char* kName = "distance";
  static constexpr int kDim = 1;
  static constexpr int kNumStates = 2;
  static constexpr bool kNeedsHeading = false;
  static constexpr bool kAllowsScale = true;
  static constexpr bool kIntegrated = true;
  static constexpr Integral kIntegral = Integral::kSpeed;
  static constexpr Observes kObserves = Observes::kVelocity;
  static constexpr bool kIsAngle[kDim] = {false};
  template <class State, typename T>
  static void Predict(const T* const* x, const SensorContext& c, T* h) {
    h[0] = (State::Speed(x[0]) + State::Speed(x[1])) * T(0.5 * c.dt);
  }
};

// Integrated gyroscope: heading change over the interval since this sensor's
// previous row,  h(x_a, x_b) = wrap(phi_b - phi_a).  The residual is wrapped.
struct HeadingChangeModel {
  static constexpr const char* kName = "heading_change";
  static constexpr int kDim = 1;
  static constexpr int kNumStates = 2;
  static constexpr bool kNeedsHeading = true;
  static constexpr bool kAllowsScale = true;
  static constexpr bool kIntegrated = true;
  static constexpr Integral kIntegral = Integral::kTurnRate;
  static constexpr Observes kObserves = Observes::kHeading;
  static constexpr bool kIsAngle[kDim] = {true};
  template <class State, typename T>
  static void Predict(const T* const* x, const SensorContext&, T* h) {
    h[0] = WrapAngle(State::Heading(x[1]) - State::Heading(x[0]));
  }
};

}  // namespace fgs

#endif  // FGS_FACTORS_MEASUREMENT_MODELS_H_
