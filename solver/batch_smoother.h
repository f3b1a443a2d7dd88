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
  int max_iterations = 100;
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
};

// Smooths sorted, checked rows (ReadLog's output).
Status SmoothLog(const Setup& setup, const std::vector<Measurement>& rows,
                 const std::string& log_path, const SmootherOptions& options,
                 SmootherResult* result);

// Solves an already built graph in place (states, biases and scales).
Status SolveGraph(const SmootherOptions& options, FactorGraph* graph,
                  ceres::Solver::Summary* summary, bool* converged);

}  // namespace fgs

#endif  // FGS_SOLVER_BATCH_SMOOTHER_H_
