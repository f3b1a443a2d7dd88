// fgs_calibrate: learns constant sensor biases and scales (and optionally
// the noise) from training logs; writes the calibrated setup.

#include <cmath>
#include <iostream>

#include "apps/app_util.h"
#include "apps/batch_heap.h"
#include "gflags/gflags.h"
#include "problems/path_list.h"
#include "problems/setup.h"
#include "solver/calibrator.h"
#include "solver/fleet_share.h"

DEFINE_string(setup, "",
              "sensor setup (YAML); biases and scales with model: constant and "
              "no value are calibrated");
DEFINE_string(logs, "",
              "training logs (CSV: t,sensor,y1[,y2]), comma separated, or "
              "@list.txt: one path a line, relative to the list's folder "
              "(docs/fleet.md)");
DEFINE_string(truths, "",
              "optional truths, one per log in the same order, comma separated "
              "or @list.txt (CSV: t,x1..xn or a subset of the columns)");
DEFINE_string(out, "", "output: the calibrated setup (YAML)");
DEFINE_bool(estimate_noise, false,
            "also re-estimate each sensor's R from the residuals and write it");
DEFINE_bool(allow_unobservable, false,
            "write the rest when some parameters are not observable (they are "
            "named on stderr)");
DEFINE_bool(allow_unconverged, false,
            "write the result, with a warning, if the solver did not converge");
DEFINE_int32(max_iterations, 200,
             "solver iterations at most per stage (1 to 10000)");
DEFINE_bool(marginal_scales, false,
            "estimate each scale by the states' marginal likelihood (log "
            "det term and the rows' mean): unbiased where the motion model "
            "fits the drive, which the default joint maximum is not (it "
            "biases speed scales high); it overcorrects where the model "
            "does not fit (docs/solver.md, \"Scales\")");
DEFINE_string(solver, "fgs",
              "fgs (Levenberg-Marquardt on the square-root system; default) "
              "or ceres (Ceres's Levenberg-Marquardt, a reference)");
DEFINE_int32(threads, 1,
             "threads (1 to 64): the logs are started and eliminated in "
             "parallel, each log on one thread at a time; the answer is the "
             "same, bit for bit, at every count (with --solver=ceres, "
             "Ceres's threads)");
DEFINE_bool(quiet, false,
            "no progress lines on stderr (under mpirun, rank 0 prints one a "
            "solver iteration)");

namespace {

std::string Stds(const Eigen::MatrixXd& cov) {
  std::string out;
  for (int i = 0; i < cov.rows(); ++i) {
    out += (i ? ", " : "") + std::to_string(std::sqrt(cov(i, i)));
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  fgs::SetUpBatchHeap(argv);
  fgs::InitProgram(
      "Calibrates constant sensor biases and scales from training logs, "
      "jointly over all logs (one calibration, a trajectory per log), with or "
      "without truths, and writes the setup with value and cov filled in for "
      "every calibrated parameter. Fails, naming them, if the logs cannot "
      "determine some parameters.\n"
      "usage: fgs_calibrate --setup=setup.yaml --logs=a.csv,b.csv|@logs.txt "
      "[--truths=ta.csv,tb.csv|@truths.txt] --out=calibrated.yaml "
      "[--estimate_noise] [--allow_unobservable] (list files: "
      "docs/fleet.md)\n"
      "Under mpirun -np P (an MPI build), the logs are spread over the P "
      "ranks, a contiguous run each balanced by rows; each rank reads, starts "
      "and eliminates only its own, and the answer is the same as in one "
      "process. Rank 0 prints and writes.",
      &argc, &argv);
  const fgs::ProgramRanks mpi(&argc, &argv);
  const fgs::Exchange* exchange = mpi.exchange();
  const int rank = mpi.rank();
  using fgs::Fail;
  // The checks before any work, agreed by every rank (a rank that stopped
  // alone would leave the others waiting).
  fgs::PathList log_list, truth_list;
  fgs::CalibratorOptions options;
  fgs::Setup setup;
  auto check = [&]() -> fgs::Status {
    FGS_RETURN_IF_ERROR(fgs::NoPositionalArguments(argc, argv));
    FGS_RETURN_IF_ERROR(fgs::RequireFlags(
        {{"setup", FLAGS_setup}, {"logs", FLAGS_logs}, {"out", FLAGS_out}}));
    if (FLAGS_max_iterations < 1 || FLAGS_max_iterations > 10000) {
      return fgs::Status::Error("--max_iterations must be in 1..10000");
    }
    if (FLAGS_threads < 1 || FLAGS_threads > 64) {
      return fgs::Status::Error("--threads must be in 1..64");
    }
    if (FLAGS_solver != "fgs" && FLAGS_solver != "ceres") {
      return fgs::Status::Error("--solver must be fgs or ceres, not '" +
                                FLAGS_solver + "'");
    }
    FGS_RETURN_IF_ERROR(fgs::ExpandPairedPathLists(
        "logs", FLAGS_logs, "truths", FLAGS_truths, &log_list, &truth_list));
    std::vector<std::pair<std::string, std::string>> inputs = {
        {"setup", FLAGS_setup}};
    for (const std::string& p : log_list.paths) inputs.push_back({"logs", p});
    for (const std::string& p : truth_list.paths) {
      inputs.push_back({"truths", p});
    }
    FGS_RETURN_IF_ERROR(fgs::CheckOutputs(inputs, {{"out", FLAGS_out}}));
    FGS_RETURN_IF_ERROR(fgs::LoadSetup(FLAGS_setup, &setup));
    return fgs::CheckCalibrationTargets(setup);
  };
  fgs::Status s = fgs::AgreeOnStatus(exchange, check());
  if (!s.ok()) return Fail(s);
  const std::vector<std::string>& log_paths = log_list.paths;
  const std::vector<std::string>& truth_paths = truth_list.paths;
  options.estimate_noise = FLAGS_estimate_noise;
  options.allow_unobservable = FLAGS_allow_unobservable;
  options.allow_unconverged = FLAGS_allow_unconverged;
  options.scale_log_det = FLAGS_marginal_scales;
  options.max_iterations = FLAGS_max_iterations;
  options.num_threads = FLAGS_threads;
  options.use_ceres = FLAGS_solver == "ceres";
  // Under mpirun: a line a solver iteration.
  options.progress = fgs::ProgramProgress(FLAGS_quiet || rank != 0,
                                          exchange != nullptr ? 0.0 : 2.0);

  std::vector<fgs::CalibrationLog> logs;
  if (s = fgs::LoadFleetShare(setup, log_paths, truth_paths, exchange, &logs,
                              &options.share, options.num_threads);
      !s.ok())
    return Fail(s);
  fgs::CalibrationResult result;
  if (s = fgs::Calibrate(setup, logs, options, &result); !s.ok())
    return Fail(s);
  if (rank != 0) return 0;  // rank 0 writes and reports
  if (s = fgs::WriteCalibratedSetup(FLAGS_out, result); !s.ok()) return Fail(s);

  std::cout << "calibrated from " << log_paths.size() << " log(s) ("
            << result.num_rows << " rows, " << result.num_states << " states"
            << (truth_paths.empty() ? "" : ", with truths") << ") in "
            << result.iterations << " solver iterations ("
            << (result.converged ? "converged" : "NOT converged")
            << "), final cost " << result.final_cost << "\n";
  for (const std::string& line :
       result.gated.Describe(setup.SensorNames(), log_paths)) {
    std::cout << "  " << line << "\n";
  }
  fgs::PrintFit(result.fit);
  for (const fgs::CalibratedParameter& p : result.parameters) {
    std::cout << "  " << p.name << ":";
    if (p.written) {
      for (int i = 0; i < p.value.size(); ++i) {
        std::cout << (i ? "," : "") << " " << p.value[i] << " +- "
                  << std::sqrt(p.cov(i, i));
      }
      if (p.has_prior) std::cout << " (prior std " << Stds(p.prior_cov) << ")";
    } else {
      std::cout << " not written";
    }
    if (!p.observable) std::cout << "  NOT OBSERVABLE: " << p.why;
    std::cout << "\n";
  }
  for (const fgs::NoiseEstimate& n : result.noise) {
    if (n.rows == 0) continue;
    std::cout << "  noise '" << n.sensor << "': std " << Stds(n.old_R) << " -> "
              << Stds(n.new_R) << " (" << n.rows << " rows, "
              << n.effective_parameters << " effective parameters)";
    if (!n.updated) std::cout << " " << n.note;
    std::cout << "\n";
  }
  if (options.estimate_noise) {
    std::cout << "  noise: " << result.noise_rounds
              << " round(s) of re-estimation\n";
  }
  std::cout << "wrote " << FLAGS_out << "\n";
  return 0;
}
