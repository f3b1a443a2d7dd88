#include "factors/sensor_registry.h"

#include "factors/measurement_factor.h"
#include "glog/logging.h"

namespace fgs {
namespace {

template <class Model, class State>
ceres::CostFunction* CreateFor(const double* y,
                               const Eigen::MatrixXd& sqrt_info,
                               const SensorContext& context, bool has_bias,
                               bool has_scale) {
  using Factor = MeasurementFactor<Model, State>;
  const typename Factor::Vector yv(y);
  return Factor::Create(yv, sqrt_info, context, has_bias, has_scale);
}

template <class Model>
ceres::CostFunction* Create(StateType state, const double* y,
                            const Eigen::MatrixXd& sqrt_info,
                            const SensorContext& context, bool has_bias,
                            bool has_scale) {
  CHECK_EQ(sqrt_info.rows(), Model::kDim);
  CHECK(!has_scale || Model::kAllowsScale);
  if (state == StateType::kCt) {
    return CreateFor<Model, CtState>(y, sqrt_info, context, has_bias,
                                     has_scale);
  }
  if constexpr (!Model::kNeedsHeading) {
    return CreateFor<Model, CvState>(y, sqrt_info, context, has_bias,
                                     has_scale);
  }
  LOG(FATAL) << Model::kName << " is not valid for cv states";
  return nullptr;
}

template <class Model>
void Predict(StateType state, const double* const* x,
             const SensorContext& context, double* h) {
  if (state == StateType::kCt) {
    Model::template Predict<CtState>(x, context, h);
    return;
  }
  if constexpr (!Model::kNeedsHeading) {
    Model::template Predict<CvState>(x, context, h);
    return;
  }
  LOG(FATAL) << Model::kName << " is not valid for cv states";
}

template <class Model>
SensorTypeInfo Entry() {
  SensorTypeInfo info;
  info.name = Model::kName;
  info.dim = Model::kDim;
  info.num_states = Model::kNumStates;
  info.needs_heading = Model::kNeedsHeading;
  info.allows_scale = Model::kAllowsScale;
  info.integrated = Model::kIntegrated;
  for (int i = 0; i < 2; ++i) {
    info.is_angle[i] = i < Model::kDim && Model::kIsAngle[i];
  }
  info.create = &Create<Model>;
  info.predict = &Predict<Model>;
  return info;
}

}  // namespace

const std::vector<SensorTypeInfo>& SensorTypes() {
  // One line per sensor type.
  static const std::vector<SensorTypeInfo> types = {
      Entry<GnssPositionModel>(), Entry<YawRateModel>(),
      Entry<RangeBearingModel>(), Entry<RangeModel>(),
      Entry<BearingModel>(),      Entry<SpeedModel>(),
      Entry<DistanceModel>(),     Entry<HeadingChangeModel>(),
  };
  return types;
}

const SensorTypeInfo* FindSensorType(const std::string& name) {
  for (const SensorTypeInfo& t : SensorTypes()) {
    if (name == t.name) return &t;
  }
  return nullptr;
}

std::string SensorTypeNames() {
  std::string names;
  for (const SensorTypeInfo& t : SensorTypes()) {
    if (!names.empty()) names += ", ";
    names += t.name;
  }
  return names;
}

}  // namespace fgs
