// The registry of state types and their motion models: what a setup's
// `state:` may name, and everything the graph, the filters and the
// simulator need of a model, without naming it. Adding a motion model is a
// struct (state_types.h, with its motion factor) and one entry in StateTypes
// below.

#ifndef FGS_FACTORS_MOTION_REGISTRY_H_
#define FGS_FACTORS_MOTION_REGISTRY_H_

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "ceres/cost_function.h"
#include "factors/state_types.h"

namespace fgs {

template <class... T>
struct TypeList {};
// Every state type, in registry order.
using StateTypes = TypeList<CvState, CtState>;

constexpr int kMaxStateDim = 8;

struct MotionModelInfo {
  int index = 0;  // in MotionModels()
  const char* name = "";
  int dim = 0;
  bool has_heading = false;
  bool share_nearby_rows = false;
  bool is_angle[kMaxStateDim] = {};
  bool is_driven[kMaxStateDim] = {};     // a random walk of the process noise
  std::vector<std::string> noise_names;  // the setup's `motion:` keys

  // The motion factor between states dt > 0 apart; the caller owns it.
  ceres::CostFunction* (*create_cost)(double dt, const double* noise) = nullptr;
  // The mean motion over dt (either sign).
  void (*propagate)(const double* x, double dt, double* out) = nullptr;
  // A state with this position and velocity.
  void (*from_position_velocity)(const double* p, const double* v,
                                 double* x) = nullptr;
  // The density of the along-track acceleration noise.
  double (*along_track_q)(const double* noise) = nullptr;
  // The std the motion noise gives a quantity over dt (0: not one of this
  // state's).
  double (*process_std)(const double* noise, Observes what,
                        double dt) = nullptr;
  // What integrated sensors integrate: the speed, and the heading (null
  // without one).
  double (*speed)(const double* x) = nullptr;
  double (*heading)(const double* x) = nullptr;
  // One exact step of the process over h, angles left unwrapped; draw()
  // returns N(0, 1) samples.
  void (*simulate_step)(const double* noise, double h,
                        const std::function<double()>& draw,
                        double* x) = nullptr;

  bool IsAngle(int i) const { return i >= 0 && i < dim && is_angle[i]; }
  std::vector<bool> AngleMask() const {
    return std::vector<bool>(is_angle, is_angle + dim);
  }
};

// Every registered model, in StateTypes order (index i is entry i).
const std::vector<MotionModelInfo>& MotionModels();
// The model of that name, or nullptr.
const MotionModelInfo* FindMotionModel(const std::string& name);
// "cv, ct" for error messages.
std::string MotionModelNames();

// Calls f(State{}) with the state type of registry index `index` (which
// must be valid) and returns its result.
template <class F, class State, class... Rest>
decltype(auto) VisitStateTypeIn(int index, F&& f, TypeList<State, Rest...>) {
  if constexpr (sizeof...(Rest) == 0) {
    return f(State{});
  } else {
    if (index == 0) return f(State{});
    return VisitStateTypeIn(index - 1, std::forward<F>(f), TypeList<Rest...>{});
  }
}
template <class F>
decltype(auto) VisitStateType(int index, F&& f) {
  return VisitStateTypeIn(index, std::forward<F>(f), StateTypes{});
}

}  // namespace fgs

#endif  // FGS_FACTORS_MOTION_REGISTRY_H_
