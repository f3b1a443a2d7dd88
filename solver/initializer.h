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

#ifndef FGS_SOLVER_INITIALIZER_H_
#define FGS_SOLVER_INITIALIZER_H_

#include "problems/factor_graph.h"

namespace fgs {

enum class InitialGuess {
  kPrior,     // every state at the prior's mean
  kFilter,    // the forward EKF pass
  kSmoother,  // forward EKF, then the RTS backward pass
};

void InitializeStates(InitialGuess guess, FactorGraph* graph);

}  // namespace fgs

#endif  // FGS_SOLVER_INITIALIZER_H_
