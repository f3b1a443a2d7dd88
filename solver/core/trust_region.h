// The solver core: Levenberg-Marquardt on the structured square-root
// system, shared by the batch smoother, the calibrator and the sliding
// window (docs/solver.md).
//
// At the current point x the residuals are linearised, r + J dx, and the
// damped model
//
//   min_dx |r + J dx|^2 + lambda |D dx|^2,   D^2 = the largest squared norm
//                                            each column of J has had,
//
// is solved by block QR (block_qr.h), never the normal equations. D makes
// the step invariant to the units of every parameter (Marquardt's scaling,
// kept monotone as Moré's); the residuals are whitened, so the cost is in
// chi-square units and every rule below is unit-free.
//
// A step is taken only if the true cost, evaluated at x + dx, is finite and
// falls by at least 1e-3 of the model's predicted decrease
//   pred = |z|^2 / 2 + lambda |D dx|^2 / 2
// (gain ratio rho = actual / pred). Damping (Nielsen's rule, as GTSAM's and
// Ceres's): a rejected step multiplies lambda by nu, then nu by 2, and
// refactorises the same linearisation; an accepted one scales lambda by
// max(1/3, 1 - (2 rho - 1)^3). The first step is always damped (lambda_0 =
// 1e-4); once a step shows the model exact over its length (rho > 0.99),
// lambda goes to 0 and the steps are Gauss-Newton steps, which converge
// quadratically and land on the answer of a linear problem exactly. Once a
// Gauss-Newton step has failed, lambda is only divided by 10 instead (a
// direction the data hardly determine makes them wild).
//
// The step v is corrected for the residuals' own curvature r_vv (their
// second derivative along v, by differences). Where its geodesic
// acceleration (Transtrum and Sethna, 2012)
//
//   (J^T J + lambda D^2) a = -J^T r_vv   (the same factorisation)
//
// is small against it, 2 t |D a| <= 0.75 |D v|, the step follows the path
// x + t v + t^2 a / 2, else the line x + t v. t is the minimum of the
// cost's true quadratic along it (curvature |J v|^2 + r^T (r_vv + J a),
// or |J v|^2 + r^T r_vv on the line; t <= 1 damped, <= 4 undamped), and the
// predicted decrease that quadratic's: where a few states are strongly
// nonlinear (a ct heading near zero speed) the path bends the step there
// and the rest keeps its length; where the residuals are large against
// their curvature the Gauss-Newton model's is off by a factor, and unscaled
// steps converge only linearly. An undamped step is taken in the plane of
// that step and the previous accepted one instead, at the true quadratic's
// minimum there, when that predicts more (docs/solver.md): it stops the
// zig-zag of Gauss-Newton on large residuals.
//
// Converged: at an undamped factorisation of the current linearisation, the
// Newton decrement delta = |z| = sqrt(g^T H^-1 g), the gradient measured
// in the posterior's own scale (no component of the step exceeds delta of
// its standard deviation), is at most 1e-6, or delta^2 / 2 is below 1e-10
// of the cost (below what a double-precision sum of the cost's terms
// resolves).
// The final Gauss-Newton step is then taken if it does not raise the cost.
// The iteration ceiling and a collapsed trust region (lambda beyond 1e16:
// no step lowers the cost) are failures.
//
// State-dependent noise (the ct motion factor; factors/
// state_dependent_noise.h) is held at the start, the solve runs to
// convergence with it held, then it is held at the solution and the solve
// goes on, until the first convergence test after holding it passes: the
// fixed point where each factor is whitened by the noise of the point it
// is linearised at (at most 20 rounds; then a failure, "did not settle").
// Moving the noise with every step instead would change the cost between the
// steps it compares (by orders of magnitude where a speed passes near 0), and
// the steps would not converge.

#ifndef FGS_SOLVER_CORE_TRUST_REGION_H_
#define FGS_SOLVER_CORE_TRUST_REGION_H_

#include <functional>
#include <memory>
#include <string>

#include "problems/least_squares.h"
#include "problems/status.h"
#include "solver/core/block_qr.h"
#include "solver/core/linearizer.h"

namespace fgs {

struct TrustRegionOptions {
  // Step attempts (factorisations) at most.
  int max_iterations = 200;
  double initial_damping = 1e-4;
  // Convergence (above): delta <= decrement_tolerance, or delta^2 / 2 <=
  // relative_tolerance * cost.
  double decrement_tolerance = 1e-6;
  double relative_tolerance = 1e-10;
  // Called after every step attempt.
  struct Iteration {
    int iteration = 0;
    double cost = 0.0;       // at the current point (after the step)
    double decrement = 0.0;  // of the last undamped factorisation, or -1
    double damping = 0.0;    // lambda of this attempt
    bool accepted = false;
  };
  std::function<void(const Iteration&)> callback;
};

struct TrustRegionSummary {
  enum class Termination {
    kConverged,
    kMaxIterations,
    kCollapsed,
    kNoiseDrift,  // the state-dependent noise did not settle
  };
  Termination termination = Termination::kMaxIterations;
  bool converged() const { return termination == Termination::kConverged; }
  std::string message;  // why it stopped, for users
  int iterations = 0;   // step attempts
  int linearizations = 0;
  int rejected = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double decrement = -1.0;  // the last undamped Newton decrement
  // When Minimize fails because the system is singular: the problem block
  // (and its component) the data and priors do not determine; else -1.
  int undetermined_block = -1;
  int undetermined_component = -1;
};

// Minimises the problem over the ordering's blocks from their current
// values. On success the problem holds the estimate (the best point found,
// also when it did not converge) and *factorization, if given, the
// undamped factorisation of the last linearisation (the covariances' source;
// null if the last one was damped). Fails, naming the residual's file and
// line, when the cost cannot be evaluated at the start, and, naming the
// block, when the undamped system is singular at the solution.
Status Minimize(LeastSquares* problem, const Ordering& ordering,
                const TrustRegionOptions& options, TrustRegionSummary* summary,
                std::unique_ptr<BlockQr>* factorization = nullptr);

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_TRUST_REGION_H_
