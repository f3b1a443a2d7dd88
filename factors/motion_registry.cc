#include "factors/motion_registry.h"

namespace fgs {
namespace {

template <class State>
void Propagate(const double* x, double dt, double* out) {
  State::Propagate(x, dt, out);
}

template <class State>
void SimulateStep(const double* noise, double h,
                  const std::function<double()>& draw, double* x) {
  auto next = [&draw]() { return draw(); };
  State::SimulateStep(noise, h, next, x);
}

template <class State>
double Speed(const double* x) {
  return State::Speed(x);
}

template <class State>
double Heading(const double* x) {
  if constexpr (State::kHasHeading) {
    return State::Heading(x);
  } else {
    return 0.0;
  }
}

template <class State>
MotionModelInfo Entry(int index) {
  static_assert(State::kDim <= kMaxStateDim, "raise kMaxStateDim");
  MotionModelInfo info;
  info.index = index;
  info.name = State::kName;
  info.dim = State::kDim;
  info.has_heading = State::kHasHeading;
  info.share_nearby_rows = State::kShareNearbyRows;
  for (int i = 0; i < State::kDim; ++i) {
    info.is_angle[i] = State::kIsAngle[i];
    info.is_driven[i] = State::kIsDriven[i];
  }
  for (const char* name : State::kNoiseNames) info.noise_names.push_back(name);
  info.create_cost = &State::CreateMotionCost;
  info.propagate = &Propagate<State>;
  info.from_position_velocity = &State::FromPositionVelocity;
  info.along_track_q = &State::AlongTrackQ;
  info.process_std = &State::ProcessStd;
  info.speed = &Speed<State>;
  info.heading = State::kHasHeading ? &Heading<State> : nullptr;
  info.simulate_step = &SimulateStep<State>;
  return info;
}

template <class... States>
std::vector<MotionModelInfo> Entries(TypeList<States...>) {
  std::vector<MotionModelInfo> entries;
  int index = 0;
  (entries.push_back(Entry<States>(index++)), ...);
  return entries;
}

}  // namespace

const std::vector<MotionModelInfo>& MotionModels() {
  static const std::vector<MotionModelInfo> models = Entries(StateTypes{});
  return models;
}

const MotionModelInfo* FindMotionModel(const std::string& name) {
  for (const MotionModelInfo& m : MotionModels()) {
    if (name == m.name) return &m;
  }
  return nullptr;
}

std::string MotionModelNames() {
  std::string names;
  for (const MotionModelInfo& m : MotionModels()) {
    if (!names.empty()) names += ", ";
    names += m.name;
  }
  return names;
}

}  // namespace fgs
