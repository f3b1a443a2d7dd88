// A solve from a start, shared by the batch smoother and the calibrator:
// first the states with the calibration (constant biases and scales) held
// where the start put it, then everything, each stage by the solver core
// (core/trust_region.h) or by Ceres (ceres_solve.h, then the core from
// Ceres's answer); then the covariances of the last stage's blocks from
// its final factorisation.
//
// The first stage lets the trajectory settle where the calibration's prior
// puts it, before the calibration may move: from a start that is still off,
// a joint step could otherwise trade a wrong trajectory for a wrong scale.

#ifndef FGS_SOLVER_SOLVE_STAGES_H_
#define FGS_SOLVER_SOLVE_STAGES_H_

#include <memory>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "problems/least_squares.h"
#include "problems/status.h"
#include "solver/core/block_qr.h"
#include "solver/core/exchange.h"
#include "solver/core/progress.h"

namespace fgs {

struct StagedSolveOptions {
  bool use_ceres = false;
  int max_iterations = 200;  // per stage
  // Ceres's threads, and the core's over the problem's parts (one log's
  // blocks each; core/linearizer.h's Ordering): the result is the same at
  // every count.
  int num_threads = 1;
  bool compute_covariances = true;
  // Each estimated scale's marginal-likelihood term (scale_log_det.h); off
  // (the default): the joint maximum over states and scales.
  bool scale_log_det = false;
  Progress* progress = nullptr;
  // For the progress lines: the logs and rows solved (every rank's); 0:
  // not shown.
  int logs = 0;
  double rows = 0.0;
  // The other ranks' logs (core/exchange.h); null: every log is here. Not
  // with use_ceres or scale_log_det.
  const Exchange* exchange = nullptr;
};

struct StagedSolveResult {
  bool converged = false;
  std::string message;
  int iterations = 0;
  int linearizations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  // The last stage's factorisation at the solution (for the fit report's
  // leverage), with MarginalCovariances called, and the blocks' covariances.
  std::unique_ptr<BlockQr> factorization;
  std::vector<Eigen::MatrixXd> covariances;
  // When the solve failed because the system is singular: the block the
  // data and priors do not determine; else -1.
  int undetermined_block = -1;
};

// first: the blocks of the first stage (empty, or equal to all: one stage);
// all: every block to estimate, in elimination order.
Status SolveInStages(LeastSquares* problem, const std::vector<int>& first,
                     const std::vector<int>& all,
                     const StagedSolveOptions& options,
                     StagedSolveResult* result);

}  // namespace fgs

#endif  // FGS_SOLVER_SOLVE_STAGES_H_
