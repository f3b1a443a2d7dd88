// A truth in a factor graph: the components a truth gives are known at the
// truth's times, and the motion model interpolates them to the measurement
// times (calibration from training logs, docs/calibration.md).
//
// The truth's times become states of the graph (FactorGraphOptions::
// extra_times). At each of them the components the truth gives are held at
// the truth's values, the others (e.g. speed and turn rate for a truth
// t,x1,x2,x4 of a ct state) stay free: the state block's fixed components
// (LeastSquares, and a ceres::SubsetManifold on the Ceres path), or the
// whole block held constant when the truth gives every component. A state at a
// measurement time between two truth times is free; the motion factors to its
// neighbours tie it to the truth, which is what "interpolated by the motion
// model" means: its estimate is the motion model's conditional mean given the
// truth on both sides (and the rows).

#ifndef FGS_PROBLEMS_TRUTH_CONSTRAINTS_H_
#define FGS_PROBLEMS_TRUTH_CONSTRAINTS_H_

#include <string>
#include <vector>

#include "problems/factor_graph.h"
#include "problems/log.h"
#include "problems/status.h"
#include "problems/trajectory.h"

namespace fgs {

// Which components of each state of a graph are held at a truth.
struct StateConstraints {
  std::vector<std::vector<int>> fixed;  // per state, ascending; empty: free

  // The number of free components of state k (the tangent size).
  int FreeSize(int k, int dim) const {
    return k < static_cast<int>(fixed.size())
               ? dim - static_cast<int>(fixed[k].size())
               : dim;
  }
  // The free components of state k, ascending.
  std::vector<int> Free(int k, int dim) const;
};

// An error naming the truth's first (last) line unless the truth's times
// reach from at or before the rows' first time to at or after their last.
Status CheckTruthCoversLog(const StateTable& truth,
                           const std::vector<Measurement>& rows,
                           const std::string& log_path);

// The truth's times that become states: from the prior's time to the first
// truth time at or after the last row (later ones would add nothing).
std::vector<double> TruthStateTimes(const StateTable& truth, double prior_t,
                                    const std::vector<Measurement>& rows);

// Sets the given components of every state to the truth (exactly at the
// truth's times, linearly interpolated between them as a starting point,
// angles along the shorter arc) and holds them fixed at the truth's times
// in graph->problem. Call after the states are initialised, before solving.
// The graph must have been built with TruthStateTimes as extra times.
void ApplyTruth(const StateTable& truth, FactorGraph* graph,
                StateConstraints* constraints);

// A starting point for the components a truth does not give: the state
// with the truth's position and the velocity of its positions (central
// differences), MotionModelInfo::from_position_velocity, with the given
// components as given; set at every state within the truth's span
// (interpolated between its times). Call before ApplyTruth.
void InitializeFromTruth(const StateTable& truth, FactorGraph* graph);

// Makes the free states consistent with the motion model next to the
// truth: a state between two truth times is predicted by the motion model
// (its residual solved for zero by Newton's method) from the nearer of its
// neighbours on the way from the truth state at each end, forward from the
// earlier one up to the middle of the run, backward from the later one
// beyond it. Two states close together (a range between odometry rows)
// are then consistent to rounding, where a linear interpolation would leave
// a motion residual of 1e6 standard deviations and the solver would spend
// its first iterations undoing it. Call after ApplyTruth.
void PredictFreeStates(const StateConstraints& constraints, FactorGraph* graph);

}  // namespace fgs

#endif  // FGS_PROBLEMS_TRUTH_CONSTRAINTS_H_
