// The automatic initial guess: an extended Kalman filter run forward over the
// graph's own factors, optionally followed by an RTS backward pass, so that no
// user ever hands in a starting point.
//
// Both passes read only the Ceres cost functions of the graph:
// - predict: the motion residual r(x_a, x_b) is solved for r = 0 by Newton's
//   method; with A = dr/dx_a, B = dr/dx_b the linearised transition is
//   F = -B^-1 A and its noise Q = B^-1 B^-T (r is whitened);
// - update: the whitened measurement residuals at a state, r(x) with
//   J = dr/dx, are an observation  -r = J dx + n,  n ~ N(0, I), applied as an
//   iterated EKF update (relinearised a few times);
// - a two-state factor (distance, heading_change) ties this state to the one
//   at its sensor's previous row: the filter carries a clone of that state
//   (stochastic cloning), so both ends keep their correlation;
// - the filter's state is augmented with every estimated constant bias and
//   scale (from its prior, or a flat stand-in without one) and the current
//   value of every random-walk bias (stepped by Q dt between its rows), so
//   that a biased sensor is not trusted as if it were unbiased.
// For a linear-Gaussian problem the forward pass is the Kalman filter and the
// backward pass the RTS smoother (the backward pass runs on the state and
// parameters, not on the clones, so with two-state factors it is an
// approximation: good enough for a starting point).
//
// Gating (SensorBlocks::gate > 0, solver/gating.h): before the update at a
// state, each row of a gated sensor is tested against the prediction (the
// predicted [x, parameters, clones] and their covariance, every row of that
// state on its own); a row that fails is not used in the update and is
// reported. An integrated sensor's gated row still ends its interval: the
// next row measures from its time (its factor starts at that state in the
// graph), so the clone is reset there as for any row; only the gated
// interval's information is lost. With kPrior the gate needs the filter's
// predictions: the forward pass runs for it, and the states and parameters
// are then put back at the prior's mean.

#ifndef FGS_SOLVER_INITIALIZER_H_
#define FGS_SOLVER_INITIALIZER_H_

#include <vector>

#include "problems/factor_graph.h"
#include "solver/gating.h"

namespace fgs {

enum class InitialGuess {
  kPrior,     // every state at the prior's mean
  kFilter,    // the forward EKF pass
  kSmoother,  // forward EKF, then the RTS backward pass
};

// The filter gates rows whether or not `gated` is given; `gated` (optional)
// receives the gated rows, in the graph's order. They stay in
// graph->measurements and in the problem (the batch smoother then removes
// them: RemoveGatedMeasurements). With kPrior and no `gated` nothing is
// gated (no filter runs).
void InitializeStates(InitialGuess guess, FactorGraph* graph,
                      std::vector<GatedMeasurement>* gated = nullptr);

}  // namespace fgs

#endif  // FGS_SOLVER_INITIALIZER_H_
