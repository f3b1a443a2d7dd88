// fgs_smooth: batch-smooths a log.

#include <cmath>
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
DEFINE_string(initial_guess, "smoother",
              "the start: smoother (the filter and an RTS pass; default), "
              "filter, prior, or a CSV of states (an estimates or truth file "
              "with t and every state column, interpolated to the states)");
DEFINE_bool(marginal_scales, false,
            "experimental: estimate each scale by its marginal likelihood "
            "(the joint maximum over states and scales is biased toward "
            "larger scales; docs/solver.md)");
DEFINE_string(solver, "fgs",
              "fgs (Levenberg-Marquardt on the square-root system; default) "
              "or ceres (Ceres's Levenberg-Marquardt, a reference)");
DEFINE_int32(max_iterations, 200,
             "solver iterations at most, per stage (1 to 10000)");
DEFINE_int32(threads, 1, "threads for --solver=ceres (1 to 64)");
DEFINE_bool(
    allow_unconverged, false,
    "write the result, with a warning, even if the solver did not converge");
DEFINE_bool(quiet, false, "no progress lines");

int main(int argc, char** argv) {
  fgs::InitProgram(
      "Batch-smooths a measurement log: the maximum a posteriori trajectory, "
      "biases and scales, the marginal covariance of every state, and how "
      "well the model fits each sensor.\n"
      "usage: fgs_smooth --setup=setup.yaml --log=log.csv --out=estimates.csv "
      "[--biases_out=biases.csv]",
      &argc, &argv);
  using fgs::Fail;
  fgs::Status s = fgs::NoPositionalArguments(argc, argv);
  if (s.ok())
    s = fgs::RequireFlags(
        {{"setup", FLAGS_setup}, {"log", FLAGS_log}, {"out", FLAGS_out}});
  const bool guess_is_file = FLAGS_initial_guess != "smoother" &&
                             FLAGS_initial_guess != "filter" &&
                             FLAGS_initial_guess != "prior";
  if (s.ok()) {
    s = fgs::CheckOutputs(
        {{"setup", FLAGS_setup},
         {"log", FLAGS_log},
         {"initial_guess", guess_is_file ? FLAGS_initial_guess : ""}},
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
  }
  if (FLAGS_solver == "fgs") {
    options.solver = fgs::BatchSolver::kCore;
  } else if (FLAGS_solver == "ceres") {
    options.solver = fgs::BatchSolver::kCeres;
  } else {
    return Fail(fgs::Status::Error("--solver must be fgs or ceres, not '" +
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
  options.scale_log_det = FLAGS_marginal_scales;
  options.progress = fgs::ProgramProgress(FLAGS_quiet);

  fgs::Setup setup;
  if (s = fgs::LoadSetup(FLAGS_setup, &setup); !s.ok()) return Fail(s);
  fgs::StateTable start;
  if (guess_is_file) {
    s = fgs::ReadStateTable(FLAGS_initial_guess, setup.state_dim(), &start);
    if (!s.ok()) return Fail(s);
    options.initial_states = &start;
  }
  std::vector<fgs::Measurement> rows;
  if (s = fgs::ReadLog(FLAGS_log, setup, &rows); !s.ok()) return Fail(s);
  fgs::SmootherResult result;
  if (s = fgs::SmoothLog(setup, rows, FLAGS_log, options, &result); !s.ok())
    return Fail(s);
  if (!result.converged) {
    fgs::Warn(FLAGS_log + ": the solver " + result.message +
              "; writing the unconverged estimates (--allow_unconverged)");
  }
  if (s = fgs::WriteEstimates(FLAGS_out, result.t, result.x, result.P); !s.ok())
    return Fail(s);
  if (!FLAGS_biases_out.empty()) {
    if (s = fgs::WriteParameterEstimates(FLAGS_biases_out, result.parameters);
        !s.ok()) {
      return Fail(s);
    }
  }
  std::cout << "smoothed " << result.num_states << " states from "
            << rows.size() << " rows in " << result.iterations
            << " iterations ("
            << (result.converged ? "converged" : "NOT converged")
            << (result.used_ceres ? ", Ceres" : "") << "), cost "
            << result.initial_cost << " -> " << result.final_cost << "\n";
  if (result.start.rows_held_back > 0) {
    std::cout << "the filter of the start held back "
              << result.start.rows_held_back
              << " rows its linearisation could not carry\n";
  }
  for (const std::string& line : result.gated.Describe(setup.SensorNames())) {
    std::cout << line << "\n";
  }
  fgs::PrintFit(result.fit);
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
