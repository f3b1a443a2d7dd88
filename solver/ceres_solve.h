// The reference path: a LeastSquares problem solved by Ceres's own
// Levenberg-Marquardt (SPARSE_NORMAL_CHOLESKY on SuiteSparse), for
// `--solver=ceres` and as a reference in tests. The one place fgs sets up a
// ceres::Solve.

#ifndef FGS_SOLVER_CERES_SOLVE_H_
#define FGS_SOLVER_CERES_SOLVE_H_

#include <vector>

#include "ceres/solver.h"
#include "problems/least_squares.h"
#include "problems/status.h"

namespace fgs {

struct CeresSolveOptions {
  int max_iterations = 500;
  int num_threads = 1;
  bool log_iterations = false;  // glog, one line per iteration
};

// The solver options of every ceres::Solve in fgs (the batch smoother's,
// the calibrator's and the window's reference path).
ceres::Solver::Options CeresOptions(const CeresSolveOptions& options);

// Solves over `blocks` (problem block indices; the others are held) from
// the current values, holding every state-dependent noise at the start.
// Fails only when Ceres reports a failure; *summary says whether it
// converged.
Status SolveWithCeres(LeastSquares* problem, const std::vector<int>& blocks,
                      const CeresSolveOptions& options,
                      ceres::Solver::Summary* summary);

}  // namespace fgs

#endif  // FGS_SOLVER_CERES_SOLVE_H_
