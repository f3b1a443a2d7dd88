// The batch smoother: the maximum a posteriori trajectory, biases and scales
// of a whole log, solved by Ceres (Levenberg-Marquardt, SPARSE_NORMAL_CHOLESKY
// on SuiteSparse), with the marginal covariance of every state and parameter
// from the block-banded information matrix at the solution.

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

struct SmootherOptions {
  InitialGuess initial_guess = InitialGuess::kSmoother;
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
  ceres::Solver::Summary summary;
  bool converged = false;
  double final_cost = 0.0;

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

// Gauss-Newton passes in square-root form (solver/block_qr.h) from the
// graph's current point over `blocks` (FactorGraph::OrderedBlocks()), each
// step kept only if it does not raise the cost, until a step moves no
// component by more than 1e-6 of its standard deviation (at most four
// linearisations); then the marginal covariance of every block, at the last
// linearisation point (within that fraction of a standard deviation of the
// estimate, so the Jacobians and the covariances are the same to that
// order). *cost is the final cost; *settled tells whether the last step was
// negligible, *passes (if given) how many linearisations it took. On a
// linear problem the first step lands on the exact answer, free of the
// normal equations' rounding, and the covariances are exact.
Status PolishAndComputeCovariances(
    const std::vector<FactorGraph::Block>& blocks, FactorGraph* graph,
    std::vector<Eigen::MatrixXd>* covs, double* cost, bool* settled,
    int* passes = nullptr);

}  // namespace fgs

#endif  // FGS_SOLVER_BATCH_SMOOTHER_H_
