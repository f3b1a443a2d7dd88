#include "factors/sensor_registry.h"

#include <type_traits>

#include "factors/measurement_factor.h"
#include "glog/logging.h"

namespace fgs {
namespace {

template <class Model>
ceres::CostFunction* Create(int state, const double* y,
                            const Eigen::MatrixXd& sqrt_info,
                            const SensorContext& context, bool has_bias,
                            bool has_scale) {
  CHECK_EQ(sqrt_info.rows(), Model::kDim);
  CHECK(!has_scale || Model::kAllowsScale);
  return VisitStateType(state, [&](auto s) -> ceres::CostFunction* {
    using State = decltype(s);
    if constexpr (Model::kNeedsHeading && !State::kHasHeading) {
      LOG(FATAL) << Model::kName << " is not valid for " << State::kName
                 << " states";
      return nullptr;
    } else {
      using Factor = MeasurementFactor<Model, State>;
      const typename Factor::Vector yv(y);
      return Factor::Create(yv, sqrt_info, context, has_bias, has_scale);
    }
  });
}

template <class Model>
void Predict(int state, const double* const* x, const SensorContext& context,
             double* h) {
  VisitStateType(state, [&](auto s) {
    using State = decltype(s);
    if constexpr (Model::kNeedsHeading && !State::kHasHeading) {
      LOG(FATAL) << Model::kName << " is not valid for " << State::kName
                 << " states";
    } else {
      Model::template Predict<State>(x, context, h);
    }
  });
}

// Model::InvertPosition, where the model has one.
template <class Model, class = void>
struct Inversion {
  static constexpr SensorTypeInfo::InvertFn kFn = nullptr;
};
template <class Model>
struct Inversion<Model, std::void_t<decltype(&Model::InvertPosition)>> {
  static constexpr SensorTypeInfo::InvertFn kFn = &Model::InvertPosition;
};

template <class Model>
SensorTypeInfo Entry() {
  SensorTypeInfo info;
  info.name = Model::kName;
  info.dim = Model::kDim;
  info.num_states = Model::kNumStates;
  info.needs_heading = Model::kNeedsHeading;
  info.allows_scale = Model::kAllowsScale;
  info.integrated = Model::kIntegrated;
  info.integral = Model::kIntegral;
  info.observes = Model::kObserves;
  for (int i = 0; i < 2; ++i) {
    info.is_angle[i] = i < Model::kDim && Model::kIsAngle[i];
  }
  info.create = &Create<Model>;
  info.predict = &Predict<Model>;
  info.invert_position = Inversion<Model>::kFn;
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
