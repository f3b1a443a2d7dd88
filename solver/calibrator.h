// The calibrator: constant sensor biases and scales learned from training
// logs (fgs_calibrate; docs/calibration.md gives the design).
//
// All logs form one joint problem. The calibration parameters, every
// constant bias s and scale k that the setup asks to estimate (model:
// constant without a value),
//
//   y = (1 + k) h(x) + s w + r,   r ~ N(0, R),   w = 1 or dt (integrated),
//
// are one parameter block each, shared by every log; each log has its own
// states (and random-walk bias states). With a truth, the components it
// gives are held at its times (problems/truth_constraints.h). Each log is
// started on its own: its filter (solver/initializer.h) with the
// calibration at its prior, or its truth. The maximum a posteriori estimate
// is found by the solver core (solve_stages.h: the trajectories first, with
// the calibration held, then everything); the covariance of each parameter
// with the trajectories marginalised out is the parameter's diagonal block
// of the inverse information matrix, from the square-root information form
// (core/block_qr.h) eliminated log by log in time order with the parameters
// last, and its selected inverse.
//
// Observability is judged from the logs (and the parameters' own priors),
// without the setup's prior on each log's first state: a parameter is not
// observable when the problem is then rank-deficient in it (no prior), or
// its posterior std exceeds kUnobservableStdRatio of its prior's.
//
// --estimate_noise re-estimates each sensor's R from its residuals at the
// solution with a degrees-of-freedom correction. A row's whitened residual
// r_i = L e_i has, in a linear-Gaussian model, E[r_i r_i^T] = I - H_i with
// H_i = J_i Sigma J_i^T its leverage (whitened Jacobian J_i, posterior
// covariance Sigma): the estimate has used up that part of the row. With
// W = mean r r^T and H = mean H_i over the sensor's N rows,
//
//   R_new = L^-1 (I - H)^-1/2 W (I - H)^-1/2 L^-T        (L^T L = R),
//   d = 1: R_new = (sum e_i^2 - sum B_i (1 - h_i)) / (N - p),
//
// B_i the motion model's share of an integrated row's variance (distance:
// q dt^3 / 12), p = sum trace(H_i) the sensor's share of the effective
// number of parameters. Its fixed point R_new = R is that of expectation-
// maximisation (the maximum-likelihood R), reached in far fewer rounds. The
// solve and the estimate alternate until every std changes by less than a
// tenth of its own statistical uncertainty, sqrt(1 / (2 dof)), dof = N d - p.

#ifndef FGS_SOLVER_CALIBRATOR_H_
#define FGS_SOLVER_CALIBRATOR_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/status.h"
#include "problems/trajectory.h"
#include "solver/core/exchange.h"
#include "solver/core/fit_report.h"
#include "solver/core/gate.h"
#include "solver/core/progress.h"

namespace fgs {

// A posterior std above this fraction of the prior's std means the data
// hold less than a quarter of the prior's information about the parameter
// (1/0.9^2 - 1 = 0.23): the estimate is mostly the prior.
constexpr double kUnobservableStdRatio = 0.9;

struct CalibrationLog {
  std::string path;               // names the log in messages
  std::vector<Measurement> rows;  // sorted and checked (ReadLog)
  bool has_truth = false;
  StateTable truth;
};

// An error unless the setup asks for some calibration (a bias or scale with
// model: constant and no value). Calibrate checks it too; a program checks
// it first, before reading the logs.
Status CheckCalibrationTargets(const Setup& setup);

// Reads the logs and truths (one truth per log, in the same order, or none)
// and checks each truth against its log; the logs on up to num_threads
// threads, the first fault in the lists' order reported.
Status LoadCalibrationLogs(const Setup& setup,
                           const std::vector<std::string>& log_paths,
                           const std::vector<std::string>& truth_paths,
                           std::vector<CalibrationLog>* logs,
                           int num_threads = 1);

// This process's share of a fleet calibrated by several processes (MPI
// ranks; core/exchange.h): the logs given to Calibrate are the fleet's logs
// first_log .. first_log + logs.size() - 1 (of num_logs), and the other
// ranks hold the rest, a contiguous run each, in rank order. Every rank
// calls Calibrate alike and gets the same result. The default: every log
// is here.
struct FleetShare {
  const Exchange* exchange = nullptr;
  int first_log = 0;
  int num_logs = 0;  // 0: the logs given
};

struct CalibratorOptions {
  bool estimate_noise = false;
  // Write the rest when some parameters are not observable: those without
  // a prior stay as they were (to be estimated), those with one get their
  // posterior (which is then mostly the prior).
  bool allow_unobservable = false;
  // Write the result, with a warning, when the solver stops at
  // max_iterations without converging (CalibrationResult::converged).
  bool allow_unconverged = false;
  int max_iterations = 200;   // solver iterations per stage
  int max_noise_rounds = 50;  // rounds of solve and re-estimate
  // Stop re-estimating R when every std changes by less than this fraction
  // of its statistical uncertainty sqrt(1 / (2 dof)).
  double noise_tolerance = 0.1;
  bool use_ceres = false;  // Ceres's Levenberg-Marquardt (a reference)
  // Experimental: the scales' marginal likelihood (solver/scale_log_det.h).
  bool scale_log_det = false;
  // Threads: each log's start and its part of every linearisation,
  // evaluation and factorisation (the answer is the same at every count);
  // with use_ceres, Ceres's.
  int num_threads = 1;
  // Progress lines for long runs (core/progress.h); null: none.
  Progress* progress = nullptr;
  // With more than one rank: not with use_ceres or scale_log_det.
  FleetShare share;
};

// One calibrated bias or scale.
struct CalibratedParameter {
  std::string sensor;
  bool is_scale = false;
  std::string name;  // "sensor 'gnss' bias", "sensor 'beacon_1' scale"
  Eigen::VectorXd value;
  Eigen::MatrixXd cov;  // the posterior covariance (everything marginalised)
  bool has_prior = false;
  Eigen::MatrixXd prior_cov;
  // The std with the logs' first-state priors left out, per component (the
  // observability test's).
  Eigen::VectorXd logs_std;
  bool observable = true;
  bool written = false;  // value and cov written to the calibrated setup
  std::string why;       // why it is not observable
};

// A sensor's re-estimated noise.
struct NoiseEstimate {
  std::string sensor;
  int rows = 0;
  Eigen::MatrixXd old_R;
  Eigen::MatrixXd new_R;
  // mean e e^T alone, without the degrees-of-freedom correction.
  Eigen::MatrixXd residual_part;
  // The sensor's effective number of parameters: sum over its rows of
  // trace(J Sigma J^T) in whitened units; dof = rows * dim - that.
  double effective_parameters = 0.0;
  double dof = 0.0;
  bool updated = false;  // false: kept the old R (see note)
  std::string note;
};

struct CalibrationResult {
  Setup setup;  // the calibrated setup (SetupToYaml)
  std::vector<CalibratedParameter> parameters;
  std::vector<NoiseEstimate> noise;       // with estimate_noise
  std::vector<std::string> unobservable;  // one message per parameter
  int iterations = 0;                     // solver iterations, all solves
  bool converged = true;                  // false only with allow_unconverged
  std::string message;                    // the last solve's
  int solves = 0;
  int noise_rounds = 0;
  double final_cost = 0.0;
  int num_states = 0;  // over all logs (every rank's)
  int num_rows = 0;
  // Rows that failed their sensor's chi-square gate (SensorSpec::gate) in
  // the first pass's filter of their log, and were left out of the
  // calibration (and of --estimate_noise's residuals); GatedRow::source is
  // the log's index.
  GatedRows gated;
  FitReport fit;  // at the solution
};

// Calibrates. Fails naming every unobservable parameter unless
// options.allow_unobservable. The result's setup is the input with value
// and cov filled in for every calibrated parameter (and R with
// estimate_noise).
Status Calibrate(const Setup& setup, const std::vector<CalibrationLog>& logs,
                 const CalibratorOptions& options, CalibrationResult* result);

// Writes the calibrated setup atomically.
Status WriteCalibratedSetup(const std::string& path,
                            const CalibrationResult& result);

}  // namespace fgs

#endif  // FGS_SOLVER_CALIBRATOR_H_
