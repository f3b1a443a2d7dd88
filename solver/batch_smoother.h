// The batch smoother: the maximum a posteriori trajectory, biases and scales
// of a whole log, with the marginal covariance of every state and parameter
// from the block-banded information matrix at the solution.
//
// The solver (SmootherOptions::solver): by default (kAuto) Gauss-Newton in
// square-root form (PolishAndComputeCovariances) from the EKF + RTS initial
// guess, which on a linear problem lands on the answer in one step and on a
// mildly nonlinear one converges in a few (data/ and the bench settle in 2
// to 5 linearisations); only if it does not settle
// there (a guess far from the optimum, a step that raises the cost, a cost
// that is not finite) does Ceres (Levenberg-Marquardt, SPARSE_NORMAL_CHOLESKY
// on SuiteSparse), the globaliser, solve from the same guess, followed by
// the square-root passes. kCeres always takes that second path.

#ifndef FGS_SOLVER_BATCH_SMOOTHER_H_
#define FGS_SOLVER_BATCH_SMOOTHER_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "ceres/solver.h"
#include "problems/factor_graph.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/status.h"
#include "problems/trajectory.h"
#include "solver/initializer.h"

namespace fgs {

enum class BatchSolver {
  kAuto,   // Gauss-Newton from the initial guess; Ceres if it does not settle
  kCeres,  // Ceres, then the square-root passes (the fallback, forced)
};

struct SmootherOptions {
  InitialGuess initial_guess = InitialGuess::kSmoother;
  BatchSolver solver = BatchSolver::kAuto;
  // Ceres's iterations at most; with kAuto it also bounds the Gauss-Newton
  // steps tried before Ceres (at most min(5, max_iterations) steps that are
  // not negligible).
  int max_iterations = 500;
  int num_threads = 1;
  bool compute_covariances = true;
  // Log each solver iteration with glog.
  bool progress = false;
  // Return the estimate even if the solver did not converge (the status is
  // then Ok and `converged` false).
  bool allow_unconverged = false;
};

struct SmootherResult {
  std::vector<double> t;
  std::vector<Eigen::VectorXd> x;
  std::vector<Eigen::MatrixXd> P;
  // Every estimated bias (one row per constant bias, one per random-walk
  // state) and scale, with covariances.
  std::vector<ParameterEstimate> parameters;
  // Ceres's summary when Ceres ran (iterations[0] is the starting point);
  // on the Gauss-Newton path only termination_type (CONVERGENCE), message,
  // initial_cost and final_cost are set and iterations is empty.
  ceres::Solver::Summary summary;
  bool converged = false;
  double final_cost = 0.0;
  // Which path gave the estimate: Gauss-Newton from the initial guess alone
  // (ceres_iterations 0) or Ceres (then its iterations, and the square-root
  // passes after it). gauss_newton_passes counts every square-root
  // linearisation, including those of a Gauss-Newton attempt that did not
  // settle before Ceres ran.
  bool used_ceres = false;
  int ceres_iterations = 0;
  int gauss_newton_passes = 0;

  // Rows that failed their sensor's chi-square gate (SensorSpec::gate) in
  // the initial-guess filter and were left out of the solve
  // (solver/gating.h), in row order.
  struct GatedRow {
    int row = 0;     // index into the sorted rows
    int line = 0;    // line in the log
    int sensor = 0;  // index into Setup::sensors
    double nis = 0.0;
    double threshold = 0.0;
  };
  std::vector<GatedRow> gated;
  std::vector<int> gated_per_sensor;  // by Setup::sensors index
};

// Smooths sorted, checked rows (ReadLog's output).
Status SmoothLog(const Setup& setup, const std::vector<Measurement>& rows,
                 const std::string& log_path, const SmootherOptions& options,
                 SmootherResult* result);

// Solves an already built graph in place (states, biases and scales) with
// Ceres (Levenberg-Marquardt, SPARSE_NORMAL_CHOLESKY on SuiteSparse).
//
// With hand_over, Ceres stops as soon as a step shows that its quadratic
// model holds: a successful step whose gain ratio (actual over predicted
// decrease) is 1 to within 1e-6 (the cost is quadratic over the whole step,
// as on a linear problem), or to within 10 % for a step that lowered the cost
// by less than 0.5, i.e. moved the estimate by less than one standard
// deviation in the joint Mahalanobis norm. The caller then finishes with
// PolishAndComputeCovariances, whose Gauss-Newton passes in square-root form
// converge from there (and are more accurate than Ceres's normal equations);
// *handed_over is then true and *converged false. SmoothLog does this, and
// lets Ceres finish by its own criteria if the passes do not settle.
Status SolveGraph(const SmootherOptions& options, FactorGraph* graph,
                  ceres::Solver::Summary* summary, bool* converged,
                  bool hand_over = false, bool* handed_over = nullptr);

struct PolishOptions {
  // Linearisations at most; the step of the last one is taken if it does
  // not raise the cost, and *settled is then false unless it was negligible.
  int max_passes = 4;
  // If > 0: stop, not settled and without taking it, at a step that is not
  // negligible and larger than this fraction of the previous one (in
  // max_i |dx_i| / sigma_i): Gauss-Newton is not contracting there.
  double max_step_ratio = 0.0;
  // Log each pass (cost, step) with glog.
  bool progress = false;
};

// The limits of SmoothLog's Gauss-Newton path from the initial guess
// (BatchSolver::kAuto): at most min(6, max_iterations + 1) linearisations,
// each step at most half the one before.
PolishOptions GaussNewtonFromGuessOptions(const SmootherOptions& options);

// Gauss-Newton passes in square-root form (solver/block_qr.h) from the
// graph's current point over `blocks` (FactorGraph::OrderedBlocks()), each
// step kept only if it does not raise the cost, until a step moves no
// component by more than 1e-6 of its standard deviation (see PolishOptions
// for the limits); then the marginal covariance of every block, at the last
// linearisation point (within that fraction of a standard deviation of the
// estimate, so the Jacobians and the covariances are the same to that
// order). *cost is the final cost and *initial_cost (if given) that of the
// starting point; *settled tells whether the last step was negligible (by
// the covariances handed out), *passes (if given) how many linearisations
// it took. On a linear problem the first step lands on the exact answer,
// free of the normal equations' rounding, and the covariances are exact.
Status PolishAndComputeCovariances(
    const std::vector<FactorGraph::Block>& blocks, FactorGraph* graph,
    std::vector<Eigen::MatrixXd>* covs, double* cost, bool* settled,
    int* passes = nullptr, const PolishOptions& options = PolishOptions(),
    double* initial_cost = nullptr);

}  // namespace fgs

#endif  // FGS_SOLVER_BATCH_SMOOTHER_H_
