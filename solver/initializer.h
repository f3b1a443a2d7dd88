// The automatic initial guess: a filter run forward over the graph's own
// factors, then an RTS backward pass, so that no user hands in a starting
// point (docs/solver.md, "The start").
//
// Both passes read only the graph's cost functions:
// - predict: the one motion prediction (factors/motion_prediction.h);
// - update: the rows at a state, each a whitened residual r with Jacobian
//   J, as an iterated EKF update with step control, starts from the
//   positions the rows give, and rows the linearisation cannot carry held
//   back (filter_update.h);
// - the filter's vector (filter_layout.h) carries the random-walk biases,
//   a clone of the state at each integrated sensor's previous row, and the
//   constant biases and scales held at their priors (consider parameters:
//   the batch solve releases them).
// For a linear-Gaussian problem without constant parameters the forward
// pass is the Kalman filter and the backward pass the RTS smoother.
//
// Gating (SensorBlocks::gate > 0, core/gate.h): before the update at a
// state, each row of a gated sensor is tested on its own against the
// prediction; a row that fails is not used and is reported. An integrated
// sensor's gated row still ends its interval (its clone is reset there).
// With kPrior the gate needs the filter's predictions: the forward pass
// runs for it, and the states are then put back at the prior's mean.
//
// The guess is always finite: a state the filter could not make finite is
// the motion model's prediction from the one before.

#ifndef FGS_SOLVER_INITIALIZER_H_
#define FGS_SOLVER_INITIALIZER_H_

#include <cstdint>
#include <vector>

#include "problems/factor_graph.h"

namespace fgs {

enum class InitialGuess {
  kPrior,     // every state at the prior's mean
  kFilter,    // the forward pass
  kSmoother,  // forward, then the RTS backward pass
};

// A row the filter's gate rejected.
struct GatedMeasurement {
  int measurement = 0;  // index into FactorGraph::measurements
  double nis = 0.0;
  double threshold = 0.0;
};

struct InitializerStats {
  int64_t rows_used = 0;
  int64_t rows_held_back = 0;  // not linear enough when they came
};

// Sets the graph's states and random-walk biases; constant biases and
// scales keep their values (their priors' means). `gated` (optional)
// receives the gated rows, in the graph's order; they stay in the graph.
void InitializeStates(InitialGuess guess, FactorGraph* graph,
                      std::vector<GatedMeasurement>* gated = nullptr,
                      InitializerStats* stats = nullptr);

}  // namespace fgs

#endif  // FGS_SOLVER_INITIALIZER_H_
