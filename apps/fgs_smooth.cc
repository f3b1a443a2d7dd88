// fgs_smooth: batch-smooths a log.

#include <iostream>

#include "apps/app_util.h"
#include "gflags/gflags.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/trajectory.h"
#include "solver/batch_smoother.h"

DEFINE_string(setup, "", "sensor setup (YAML)");
DEFINE_string(log, "", "measurement log (CSV: t,sensor,y1[,y2])");
DEFINE_string(out, "", "output: every state with its covariance (CSV)");
DEFINE_string(
    biases_out, "",
    "output: every estimated bias and scale with its covariance (CSV)");
DEFINE_string(
    initial_guess, "smoother",
    "starting point: smoother (EKF + RTS pass), filter (EKF pass) or prior");
DEFINE_string(solver, "auto",
              "auto (Gauss-Newton in square-root form from the initial guess; "
              "Ceres only if it does not converge there) or ceres (always "
              "Ceres's Levenberg-Marquardt first)");
DEFINE_int32(max_iterations, 500,
             "solver iterations at most (1 to 10000); with --solver=auto also "
             "bounds the Gauss-Newton steps tried before Ceres");
DEFINE_int32(threads, 1, "threads for the solver (1 to 64)");
DEFINE_bool(
    allow_unconverged, false,
    "write the result, with a warning, even if the solver did not converge");
DEFINE_bool(progress, false, "log every solver iteration");

int main(int argc, char** argv) {
  fgs::InitProgram(
      "Batch-smooths a measurement log: the maximum a posteriori trajectory, "
      "biases and scales, and the marginal covariance of every state.\n"
      "usage: fgs_smooth --setup=setup.yaml --log=log.csv --out=estimates.csv "
      "[--biases_out=biases.csv]",
      &argc, &argv);
  using fgs::Fail;
  fgs::Status s = fgs::NoPositionalArguments(argc, argv);
  if (s.ok())
    s = fgs::RequireFlags(
        {{"setup", FLAGS_setup}, {"log", FLAGS_log}, {"out", FLAGS_out}});
  if (s.ok()) {
    s = fgs::CheckOutputs(
        {{"setup", FLAGS_setup}, {"log", FLAGS_log}},
        {{"out", FLAGS_out}, {"biases_out", FLAGS_biases_out}});
  }
  if (!s.ok()) return Fail(s);
  fgs::SmootherOptions options;
  if (FLAGS_initial_guess == "smoother") {
    options.initial_guess = fgs::InitialGuess::kSmoother;
  } else if (FLAGS_initial_guess == "filter") {
    options.initial_guess = fgs::InitialGuess::kFilter;
  } else if (FLAGS_initial_guess == "prior") {
    options.initial_guess = fgs::InitialGuess::kPrior;
  } else {
    return Fail(fgs::Status::Error(
        "--initial_guess must be smoother, filter or prior, not '" +
        FLAGS_initial_guess + "'"));
  }
  if (FLAGS_solver == "auto") {
    options.solver = fgs::BatchSolver::kAuto;
  } else if (FLAGS_solver == "ceres") {
    options.solver = fgs::BatchSolver::kCeres;
  } else {
    return Fail(fgs::Status::Error("--solver must be auto or ceres, not '" +
                                   FLAGS_solver + "'"));
  }
  if (FLAGS_max_iterations < 1 || FLAGS_max_iterations > 10000) {
    return Fail(fgs::Status::Error("--max_iterations must be in 1..10000"));
  }
  if (FLAGS_threads < 1 || FLAGS_threads > 64) {
    return Fail(fgs::Status::Error("--threads must be in 1..64"));
  }
  options.max_iterations = FLAGS_max_iterations;
  options.num_threads = FLAGS_threads;
  options.allow_unconverged = FLAGS_allow_unconverged;
  options.progress = FLAGS_progress;

  fgs::Setup setup;
  if (s = fgs::LoadSetup(FLAGS_setup, &setup); !s.ok()) return Fail(s);
  std::vector<fgs::Measurement> rows;
  if (s = fgs::ReadLog(FLAGS_log, setup, &rows); !s.ok()) return Fail(s);
  fgs::SmootherResult result;
  if (s = fgs::SmoothLog(setup, rows, FLAGS_log, options, &result); !s.ok())
    return Fail(s);
  if (!result.converged) {
    std::cerr << "fgs_smooth: warning: " << FLAGS_log
              << ": the solver did not converge (" << result.summary.message
              << "); writing the unconverged estimates (--allow_unconverged)\n";
  }
  if (s = fgs::WriteEstimates(FLAGS_out, result.t, result.x, result.P); !s.ok())
    return Fail(s);
  if (!FLAGS_biases_out.empty()) {
    if (s = fgs::WriteParameterEstimates(FLAGS_biases_out, result.parameters);
        !s.ok()) {
      return Fail(s);
    }
  }
  std::cout << "smoothed " << result.t.size() << " states from " << rows.size()
            << " rows in " << result.ceres_iterations
            << " Ceres iterations and " << result.gauss_newton_passes
            << " Gauss-Newton passes ("
            << (result.converged ? "converged" : "NOT converged")
            << "), final cost " << result.final_cost << "\n";
  // Gated rows per sensor, with the log lines of the first few.
  for (size_t i = 0; i < result.gated_per_sensor.size(); ++i) {
    if (result.gated_per_sensor[i] == 0) continue;
    std::cout << "gated " << result.gated_per_sensor[i] << " rows of sensor "
              << setup.sensors[i].name << " (lines";
    int listed = 0;
    for (const auto& g : result.gated) {
      if (g.sensor != static_cast<int>(i)) continue;
      if (listed++ == 10) {
        std::cout << " ...";
        break;
      }
      std::cout << (listed > 1 ? ", " : " ") << g.line;
    }
    std::cout << ")\n";
  }
  for (const fgs::ParameterEstimate& p : result.parameters) {
    if (p.t != result.t.front()) continue;  // random walks: see --biases_out
    std::cout << "  " << p.sensor << ":";
    for (int i = 0; i < p.value.size(); ++i) {
      std::cout << " " << p.value[i] << " +- " << std::sqrt(p.cov(i, i));
    }
    std::cout << "\n";
  }
  std::cout << "wrote " << FLAGS_out;
  if (!FLAGS_biases_out.empty()) std::cout << " and " << FLAGS_biases_out;
  std::cout << "\n";
  return 0;
}
