// The batch smoother: the maximum a posteriori trajectory, biases and scales
// of a whole log, with the marginal covariance of every state and parameter,
// and a report of how well the model fits (docs/solver.md).
//
// 1. The graph of the log (problems/factor_graph.h).
// 2. A start: the filter's (initializer.h), or a table of states.
// 3. The solver core (core/trust_region.h), in two stages when the setup
//    estimates constant biases or scales: first the states with those held
//    at their priors' means, then everything. (--solver=ceres: Ceres's own
//    Levenberg-Marquardt instead, from the same start.)
// 4. The covariances from the final factorisation; the determinacy test
//    (determinacy.h); the fit report (core/fit_report.h).

#ifndef FGS_SOLVER_BATCH_SMOOTHER_H_
#define FGS_SOLVER_BATCH_SMOOTHER_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/status.h"
#include "problems/trajectory.h"
#include "solver/core/fit_report.h"
#include "solver/core/gate.h"
#include "solver/core/progress.h"
#include "solver/initializer.h"

namespace fgs {

enum class BatchSolver {
  kCore,   // fgs's Levenberg-Marquardt on the square-root system
  kCeres,  // Ceres's Levenberg-Marquardt (a reference)
};

struct SmootherOptions {
  InitialGuess initial_guess = InitialGuess::kSmoother;
  // If set, the start instead of the filter's (every state column).
  const StateTable* initial_states = nullptr;
  BatchSolver solver = BatchSolver::kCore;
  int max_iterations = 200;  // per stage
  int num_threads = 1;       // Ceres only
  bool compute_covariances = true;
  // Experimental: the scales' marginal likelihood (solver/scale_log_det.h)
  // instead of the joint maximum (the default, as the window's).
  bool scale_log_det = false;
  // Return the estimate even if the solver did not converge (the status is
  // then Ok and `converged` false).
  bool allow_unconverged = false;
  // Progress lines for long runs (core/progress.h); null: none.
  Progress* progress = nullptr;
};

struct SmootherResult {
  // Every state, and every distinct row time that shares a state a little
  // apart (its estimate the state's moved by the motion model's mean).
  std::vector<double> t;
  std::vector<Eigen::VectorXd> x;
  std::vector<Eigen::MatrixXd> P;
  // Every estimated bias (one row per constant bias, one per random-walk
  // state) and scale, with covariances.
  std::vector<ParameterEstimate> parameters;
  bool converged = false;
  std::string message;  // the solver's
  int iterations = 0;   // step attempts, all stages
  int linearizations = 0;
  bool used_ceres = false;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int num_states = 0;
  GatedRows gated;
  InitializerStats start;
  FitReport fit;
};

// Smooths sorted, checked rows (ReadLog's output).
Status SmoothLog(const Setup& setup, const std::vector<Measurement>& rows,
                 const std::string& log_path, const SmootherOptions& options,
                 SmootherResult* result);

}  // namespace fgs

#endif  // FGS_SOLVER_BATCH_SMOOTHER_H_
