// fgs_smooth: batch-smooths a log, or many logs of one setup (--logs,
// solver/smooth_many.h, docs/fleet.md).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <iostream>

#include "apps/app_util.h"
#include "apps/batch_heap.h"
#include "gflags/gflags.h"
#include "problems/log.h"
#include "problems/path_list.h"
#include "problems/setup.h"
#include "problems/trajectory.h"
#include "solver/batch_smoother.h"
#include "solver/smooth_many.h"

DEFINE_string(setup, "", "sensor setup (YAML)");
DEFINE_string(log, "", "measurement log (CSV: t,sensor,y1[,y2])");
DEFINE_string(logs, "",
              "instead of --log, many logs of the one setup, each smoothed on "
              "its own: comma separated, or @list.txt (one path a line, "
              "relative to the list's folder; docs/fleet.md); needs --out_dir");
DEFINE_string(out, "", "output: every state with its covariance (CSV)");
DEFINE_string(out_dir, "",
              "with --logs, instead of --out: the folder (created if missing) "
              "for one <stem>.csv per log");
DEFINE_string(
    biases_out, "",
    "output: every estimated bias and scale with its covariance (CSV)");
DEFINE_bool(write_biases, false,
            "with --logs, instead of --biases_out: also <stem>.biases.csv per "
            "log in --out_dir");
DEFINE_string(initial_guess, "smoother",
              "the start: smoother (the filter and an RTS pass; default), "
              "filter, prior, or a CSV of states (an estimates or truth file "
              "with t and every state column, interpolated to the states)");
DEFINE_bool(marginal_scales, false,
            "estimate each scale by the states' marginal likelihood (log "
            "det term and the rows' mean): unbiased where the motion model "
            "fits the drive, which the default joint maximum is not (it "
            "biases speed scales high); it overcorrects where the model "
            "does not fit (docs/solver.md, \"Scales\")");
DEFINE_string(solver, "fgs",
              "fgs (Levenberg-Marquardt on the square-root system; default) "
              "or ceres (Ceres's Levenberg-Marquardt, a reference)");
DEFINE_int32(max_iterations, 200,
             "solver iterations at most, per stage (1 to 10000)");
DEFINE_int32(threads, 1,
             "with --log: threads for --solver=ceres; with --logs: logs "
             "smoothed at once, each solve on one thread (1 to 64)");
DEFINE_bool(
    allow_unconverged, false,
    "write the result, with a warning, even if the solver did not converge");
DEFINE_bool(quiet, false, "no progress lines");

namespace {

// fgs_smooth --logs: every log of the list into --out_dir, a summary table.
int SmoothFleet(const fgs::SmootherOptions& smoother,
                const fgs::Exchange* exchange) {
  using fgs::Fail;
  const auto start = std::chrono::steady_clock::now();
  fgs::PathList logs;
  fgs::Status s = fgs::ExpandPathList("logs", FLAGS_logs, &logs);
  fgs::Setup setup;
  if (s.ok()) s = fgs::LoadSetup(FLAGS_setup, &setup);
  // Agreed by every rank (one that stopped alone would leave the others
  // waiting).
  s = fgs::AgreeOnStatus(exchange, s);
  if (!s.ok()) return Fail(s);
  fgs::SmoothManyOptions options;
  options.smoother = smoother;
  options.num_threads = FLAGS_threads;
  options.out_dir = FLAGS_out_dir;
  options.write_biases = FLAGS_write_biases;
  options.other_inputs = {FLAGS_setup};
  options.exchange = exchange;
  const int ranks = exchange != nullptr ? exchange->size() : 1;
  options.progress = fgs::ProgramProgress(
      FLAGS_quiet || (exchange != nullptr && exchange->rank() != 0));
  std::vector<fgs::LogSmoothing> results;
  if (s = fgs::SmoothMany(setup, logs, options, &results); !s.ok())
    return Fail(s);
  const int failed = fgs::CountFailed(results);
  if (exchange != nullptr && exchange->rank() != 0) return failed > 0 ? 1 : 0;
  for (const std::string& line : fgs::SummaryTable(results)) {
    std::cout << line << "\n";
  }
  std::string failed_names;
  int written = 0;
  for (const fgs::LogSmoothing& r : results) {
    for (const std::string& note : r.notes) {
      std::cout << r.log << ": " << note << "\n";
    }
    for (const std::string& w : r.warnings) fgs::Warn(r.log + ": " + w);
    written += r.written;
    if (!r.status.ok())
      failed_names += (failed_names.empty() ? "" : ", ") + r.log;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  std::cout << "smoothed " << results.size()
            << (results.size() == 1 ? " log (" : " logs (") << written
            << " written, " << failed << " failed) on "
            << (ranks > 1 ? std::to_string(ranks) + " ranks of " : "")
            << std::min<size_t>(FLAGS_threads, results.size())
            << " thread(s) in " << std::fixed << std::setprecision(2) << seconds
            << " s into " << FLAGS_out_dir << "\n";
  std::cout.flush();
  if (failed > 0) {
    return Fail(fgs::Status::Error(
        std::to_string(failed) + " of " + std::to_string(results.size()) +
        " logs failed (" + failed_names + "; see the table); " +
        (written > 0 ? "the others' outputs are written" : "nothing written")));
  }
  return 0;
}

// --log/--logs, --out/--out_dir and their companions: which mode, and an
// error for a mixture.
fgs::Status CheckMode(bool guess_is_file) {
  auto both = [](const char* a, const char* b, const char* why) {
    return fgs::Status::Error(std::string("--") + a + " and --" + b +
                              " are mutually exclusive (" + why + ")");
  };
  if (!FLAGS_log.empty() && !FLAGS_logs.empty()) {
    return both("log", "logs", "one log, or a list of logs");
  }
  if (!FLAGS_out.empty() && !FLAGS_out_dir.empty()) {
    return both("out", "out_dir",
                "--out is one log's estimates, --out_dir the folder for "
                "--logs");
  }
  if (FLAGS_logs.empty()) {
    if (!FLAGS_out_dir.empty()) {
      return fgs::Status::Error(
          "--out_dir goes with --logs; one --log writes --out");
    }
    if (FLAGS_write_biases) {
      return fgs::Status::Error(
          "--write_biases goes with --logs; one --log writes --biases_out");
    }
    return fgs::Status::Ok();
  }
  if (!FLAGS_out.empty()) {
    return fgs::Status::Error(
        "--out is one file: with --logs give --out_dir, the folder for one "
        "<stem>.csv per log");
  }
  if (!FLAGS_biases_out.empty()) {
    return fgs::Status::Error(
        "--biases_out is one file: with --logs give --write_biases, for one "
        "<stem>.biases.csv per log in --out_dir");
  }
  if (guess_is_file) {
    return fgs::Status::Error(
        "--initial_guess=FILE is one log's start: with --logs it must be "
        "smoother, filter or prior");
  }
  return fgs::RequireFlags(
      {{"setup", FLAGS_setup}, {"out_dir", FLAGS_out_dir}});
}

}  // namespace

int main(int argc, char** argv) {
  fgs::SetUpBatchHeap(argv);
  fgs::InitProgram(
      "Batch-smooths a measurement log: the maximum a posteriori trajectory, "
      "biases and scales, the marginal covariance of every state, and how "
      "well the model fits each sensor.\n"
      "usage: fgs_smooth --setup=setup.yaml --log=log.csv --out=estimates.csv "
      "[--biases_out=biases.csv]\n"
      "   or: fgs_smooth --setup=setup.yaml --logs=@logs.txt|a.csv,b.csv "
      "--out_dir=DIR [--write_biases] [--threads=N] (docs/fleet.md)\n"
      "With --logs under mpirun -np P (an MPI build), the P ranks smooth a "
      "contiguous run of the logs each, balanced by rows; rank 0 prints the "
      "table.",
      &argc, &argv);
  const fgs::ProgramRanks mpi(&argc, &argv);
  const fgs::Exchange* exchange = mpi.exchange();
  using fgs::Fail;
  fgs::Status s = fgs::NoPositionalArguments(argc, argv);
  const bool guess_is_file = FLAGS_initial_guess != "smoother" &&
                             FLAGS_initial_guess != "filter" &&
                             FLAGS_initial_guess != "prior";
  const bool fleet = !FLAGS_logs.empty();
  if (s.ok()) s = CheckMode(guess_is_file);
  if (s.ok() && !fleet && exchange != nullptr && exchange->size() > 1) {
    s = fgs::Status::Error(
        "--log under mpirun -np " + std::to_string(exchange->size()) +
        ": one log is one process; give --logs to spread many over the ranks");
  }
  if (s.ok() && !fleet)
    s = fgs::RequireFlags(
        {{"setup", FLAGS_setup}, {"log", FLAGS_log}, {"out", FLAGS_out}});
  if (s.ok() && !fleet) {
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
  if (fleet) return SmoothFleet(options, exchange);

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
