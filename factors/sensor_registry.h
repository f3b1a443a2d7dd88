// The registry of sensor types: what a setup file may name, and how a log row
// of that type becomes a Ceres cost.

#ifndef FGS_FACTORS_SENSOR_REGISTRY_H_
#define FGS_FACTORS_SENSOR_REGISTRY_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "ceres/cost_function.h"
#include "factors/measurement_models.h"
#include "factors/motion_registry.h"

namespace fgs {

struct SensorTypeInfo {
  // The cost of one row, for states of the model with registry index
  // `state` (MotionModelInfo::index); the caller owns it.
  using CreateFn = ceres::CostFunction* (*)(int state, const double* y,
                                            const Eigen::MatrixXd& sqrt_info,
                                            const SensorContext& context,
                                            bool has_bias, bool has_scale);
  // h(x) in doubles; x as in the model's Predict.
  using PredictFn = void (*)(int state, const double* const* x,
                             const SensorContext& context, double* h);
  // The position a row gives on its own, y with its bias and scale
  // removed; null for types that give none.
  using InvertFn = bool (*)(const double* y, const SensorContext& context,
                            double* p);

  const char* name;
  int dim;
  int num_states;
  bool needs_heading;
  bool allows_scale;
  bool integrated;
  Integral integral;
  Observes observes;
  bool is_angle[2];
  CreateFn create;
  PredictFn predict;
  InvertFn invert_position;

  bool ValidFor(const MotionModelInfo& state) const {
    return !needs_heading || state.has_heading;
  }
};

// Every registered type, in registration order.
const std::vector<SensorTypeInfo>& SensorTypes();

// The type of that name, or nullptr.
const SensorTypeInfo* FindSensorType(const std::string& name);

// "gnss_position, yaw_rate, ..." for error messages.
std::string SensorTypeNames();

}  // namespace fgs

#endif  // FGS_FACTORS_SENSOR_REGISTRY_H_
