// The one generic measurement factor: it turns any model of
// measurement_models.h into a whitened Ceres cost.
//
//   y = (1 + k) h(x) + s w + r,   r ~ N(0, R)
//
//   e = wrap(y - (1 + k) h(x) - s w)        (angle components wrapped)
//   residual = L e,   L upper triangular with L^T L = R^-1
//
// with w = 1, or w = dt for the integrated types, whose offset is a rate.
// s is the sensor's bias (a constant parameter, or the random-walk bias state
// at the row's time) and k its scale error; either may be absent. A scale
// with 1 + k <= 0 is impossible: the cost cannot be evaluated there, so no
// solver step can take it there.
//
// A row tied to a state a little earlier or later (SensorContext::offset)
// is predicted from the state moved to the row's time by the motion model's
// mean: h(f(x, offset)).
//
// Parameter blocks, in order: the model's states (x_a, x_b for two-state
// models), then the bias if present, then the scale if present.

#ifndef FGS_FACTORS_MEASUREMENT_FACTOR_H_
#define FGS_FACTORS_MEASUREMENT_FACTOR_H_

#include "Eigen/Core"
#include "ceres/autodiff_cost_function.h"
#include "factors/angles.h"
#include "factors/measurement_models.h"

namespace fgs {

template <class Model, class State>
class MeasurementFactor {
 public:
  static constexpr int kDim = Model::kDim;
  using Matrix = Eigen::Matrix<double, kDim, kDim>;
  using Vector = Eigen::Matrix<double, kDim, 1>;

  MeasurementFactor(const Vector& y, const Matrix& sqrt_information,
                    const SensorContext& context, bool has_bias, bool has_scale)
      : y_(y),
        sqrt_information_(sqrt_information),
        context_(context),
        has_bias_(has_bias),
        has_scale_(has_scale) {}

  template <typename T>
  bool Evaluate(const T* const* parameters, T* residual) const {
    constexpr int kStates = Model::kNumStates;
    T moved[kStates][State::kDim];
    const T* states[kStates];
    for (int i = 0; i < kStates; ++i) {
      states[i] = parameters[i];
      if (context_.offset[i] != 0.0) {
        State::Propagate(parameters[i], context_.offset[i], moved[i]);
        states[i] = moved[i];
      }
    }
    T h[kDim];
    Model::template Predict<State>(states, context_, h);
    int next = kStates;
    const T* bias = has_bias_ ? parameters[next++] : nullptr;
    const T scale = has_scale_ ? T(1.0) + parameters[next][0] : T(1.0);
    if (!(ScalarPart(scale) > 0.0)) return false;
    const double bias_weight = Model::kIntegrated ? context_.dt : 1.0;
    T e[kDim];
    for (int i = 0; i < kDim; ++i) {
      T predicted = scale * h[i];
      if (bias != nullptr) predicted += T(bias_weight) * bias[i];
      e[i] = T(y_[i]) - predicted;
      if (Model::kIsAngle[i]) e[i] = WrapAngle(e[i]);
    }
    for (int i = 0; i < kDim; ++i) {
      residual[i] = T(0.0);
      for (int j = i; j < kDim; ++j) {
        residual[i] += T(sqrt_information_(i, j)) * e[j];
      }
    }
    return true;
  }

  // Ceres calls the functor with one pointer per parameter block.
  template <typename T>
  bool operator()(const T* p0, T* r) const {
    const T* p[] = {p0};
    return Evaluate(p, r);
  }
  template <typename T>
  bool operator()(const T* p0, const T* p1, T* r) const {
    const T* p[] = {p0, p1};
    return Evaluate(p, r);
  }
  template <typename T>
  bool operator()(const T* p0, const T* p1, const T* p2, T* r) const {
    const T* p[] = {p0, p1, p2};
    return Evaluate(p, r);
  }
  template <typename T>
  bool operator()(const T* p0, const T* p1, const T* p2, const T* p3,
                  T* r) const {
    const T* p[] = {p0, p1, p2, p3};
    return Evaluate(p, r);
  }

  // The autodiff cost function for this block layout.
  static ceres::CostFunction* Create(const Vector& y,
                                     const Matrix& sqrt_information,
                                     const SensorContext& context,
                                     bool has_bias, bool has_scale) {
    auto* f = new MeasurementFactor(y, sqrt_information, context, has_bias,
                                    has_scale);
    constexpr int N = State::kDim;
    constexpr int D = kDim;
    using F = MeasurementFactor;
    if constexpr (Model::kNumStates == 1) {
      if (has_bias && has_scale)
        return new ceres::AutoDiffCostFunction<F, D, N, D, 1>(f);
      if (has_bias) return new ceres::AutoDiffCostFunction<F, D, N, D>(f);
      if (has_scale) return new ceres::AutoDiffCostFunction<F, D, N, 1>(f);
      return new ceres::AutoDiffCostFunction<F, D, N>(f);
    } else {
      static_assert(Model::kNumStates == 2, "one or two states");
      if (has_bias && has_scale)
        return new ceres::AutoDiffCostFunction<F, D, N, N, D, 1>(f);
      if (has_bias) return new ceres::AutoDiffCostFunction<F, D, N, N, D>(f);
      if (has_scale) return new ceres::AutoDiffCostFunction<F, D, N, N, 1>(f);
      return new ceres::AutoDiffCostFunction<F, D, N, N>(f);
    }
  }

 private:
  Vector y_;
  Matrix sqrt_information_;
  SensorContext context_;
  bool has_bias_;
  bool has_scale_;
};

}  // namespace fgs

#endif  // FGS_FACTORS_MEASUREMENT_FACTOR_H_
