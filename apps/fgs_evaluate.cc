// fgs_evaluate: RMSE and NEES of estimates against a truth, and optionally
// the plots of tools/plot_fgs.py (--plot_dir).

#include <limits.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include "apps/app_util.h"
#include "gflags/gflags.h"
#include "problems/metrics.h"
#include "problems/parameter_table.h"
#include "problems/setup.h"
#include "problems/trajectory.h"

DEFINE_string(estimates, "",
              "estimates with covariances (CSV, as fgs_smooth writes)");
DEFINE_string(truth, "", "truth (CSV t,x1..xn, or a subset of the columns)");
DEFINE_string(setup, "",
              "sensor setup (YAML, optional): the estimates' and the truth's "
              "columns are checked against its state model, and it is given "
              "to the plots (sensor positions)");
DEFINE_double(time_tolerance, 1e-9,
              "a truth row and an estimate match when their times differ by "
              "at most this many seconds (the nearest estimate is taken)");
DEFINE_string(biases, "",
              "optional, with --truth_biases: bias and scale estimates (as "
              "fgs_smooth --biases_out writes) to score against the truth");
DEFINE_string(truth_biases, "",
              "the true biases and scales (as fgs_simulate --truth_biases "
              "writes): per constant its error and z = error / reported std; "
              "per random walk its RMSE and NEES over the rows matched");
DEFINE_string(plot_dir, "",
              "after evaluating, write the plots of tools/plot_fgs.py "
              "(trajectory, errors, NEES) into this folder (created if "
              "missing); runs /usr/bin/python3 on plot_fgs.py from "
              "$FGS_TOOLS_DIR if set, else from ../tools beside the "
              "executable's folder");

namespace {

constexpr const char* kPython = "/usr/bin/python3";

bool IsFile(const std::string& path) {
  struct stat st;
  return stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

// Where tools/plot_fgs.py is: $FGS_TOOLS_DIR, else ../tools relative to the
// real path of this executable (the build tree lies in the source tree).
fgs::Status FindPlotTool(std::string* script) {
  const char* env = getenv("FGS_TOOLS_DIR");
  if (env != nullptr && env[0] != '\0') {
    *script = std::string(env) + "/plot_fgs.py";
    if (!IsFile(*script)) {
      return fgs::Status::Error("--plot_dir: FGS_TOOLS_DIR=" +
                                std::string(env) + " has no plot_fgs.py");
    }
    return fgs::Status::Ok();
  }
  char exe[PATH_MAX];
  if (realpath("/proc/self/exe", exe) == nullptr) {
    return fgs::Status::Error(
        "--plot_dir: cannot find tools/plot_fgs.py (/proc/self/exe: " +
        std::string(std::strerror(errno)) +
        "); set FGS_TOOLS_DIR to the source tree's tools folder");
  }
  std::string dir = exe;
  dir = dir.substr(0, dir.find_last_of('/'));
  *script = dir + "/../tools/plot_fgs.py";
  if (!IsFile(*script)) {
    return fgs::Status::Error(
        "--plot_dir: cannot find plot_fgs.py: not in " + dir +
        "/../tools; set FGS_TOOLS_DIR to the source tree's tools folder");
  }
  return fgs::Status::Ok();
}

// Runs python on the script with args; its stdout is ours, its stderr is
// collected: on success passed on, on failure its last line goes into the
// one-line error.
fgs::Status RunPlotTool(const std::string& script,
                        const std::vector<std::string>& args) {
  std::vector<std::string> argv_s = {kPython, script};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  int pipe_fd[2];
  if (pipe(pipe_fd) != 0) {
    return fgs::Status::Error("--plot_dir: pipe: " +
                              std::string(std::strerror(errno)));
  }
  std::fflush(stdout);
  std::cout.flush();
  const pid_t pid = fork();
  if (pid < 0) {
    close(pipe_fd[0]);
    close(pipe_fd[1]);
    return fgs::Status::Error("--plot_dir: fork: " +
                              std::string(std::strerror(errno)));
  }
  if (pid == 0) {
    close(pipe_fd[0]);
    dup2(pipe_fd[1], STDERR_FILENO);
    close(pipe_fd[1]);
    execv(kPython, argv.data());
    const std::string msg = std::string("cannot run ") + kPython + ": " +
                            std::strerror(errno) + "\n";
    (void)!write(STDERR_FILENO, msg.data(), msg.size());
    _exit(127);
  }
  close(pipe_fd[1]);
  std::string err;
  char buf[4096];
  for (;;) {
    const ssize_t n = read(pipe_fd[0], buf, sizeof(buf));
    if (n > 0) {
      err.append(buf, static_cast<size_t>(n));
    } else if (n == 0 || errno != EINTR) {
      break;
    }
  }
  close(pipe_fd[0]);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
    std::cerr << err;
    return fgs::Status::Ok();
  }
  // The last non-empty line of its stderr says why.
  std::string last;
  size_t end = err.size();
  while (end > 0) {
    const size_t begin = err.rfind('\n', end - 1);
    const size_t from = begin == std::string::npos ? 0 : begin + 1;
    last = err.substr(from, end - from);
    if (last.find_first_not_of(" \t\r") != std::string::npos) break;
    last.clear();
    if (begin == std::string::npos) break;
    end = begin;
  }
  const std::string how =
      WIFEXITED(status)
          ? "exited with status " + std::to_string(WEXITSTATUS(status))
          : "was killed by signal " + std::to_string(WTERMSIG(status));
  return fgs::Status::Error("--plot_dir: plotting failed: " + script + " " +
                            how + (last.empty() ? "" : ": " + last));
}

}  // namespace

int main(int argc, char** argv) {
  fgs::InitProgram(
      "Compares estimates with a truth at the truth's times: the rows "
      "matched and skipped, position and velocity RMSE (and heading RMSE "
      "for ct), and the average NEES over the truth's components (angle "
      "errors wrapped) against the 95 % chi-square interval of the mean for "
      "the NEES series' effective sample size (its rows are correlated in "
      "time; docs/formats.md).\n"
      "usage: fgs_evaluate --estimates=estimates.csv --truth=truth.csv "
      "[--setup=setup.yaml] [--time_tolerance=S] [--biases=B "
      "--truth_biases=TB] [--plot_dir=DIR]",
      &argc, &argv);
  using fgs::Fail;
  fgs::Status s = fgs::NoPositionalArguments(argc, argv);
  if (s.ok())
    s = fgs::RequireFlags(
        {{"estimates", FLAGS_estimates}, {"truth", FLAGS_truth}});
  if (s.ok() && !(FLAGS_time_tolerance >= 0.0 && FLAGS_time_tolerance <= 1e6))
    s = fgs::Status::Error("--time_tolerance must lie in [0, 1e6] s");
  if (s.ok() && FLAGS_biases.empty() != FLAGS_truth_biases.empty())
    s = fgs::Status::Error("--biases and --truth_biases go together");
  if (!s.ok()) return Fail(s);
  // Read before any output, so that a bad file leaves no half a report.
  std::vector<fgs::ParameterEstimate> biases, truth_biases;
  if (!FLAGS_biases.empty()) {
    bool cov = false;
    if (s = fgs::ReadParameterTable(FLAGS_biases, &biases, &cov); !s.ok())
      return Fail(s);
    if (!cov) {
      return Fail(fgs::Status::AtLine(
          FLAGS_biases, 1, "--biases has no covariance columns P11..."));
    }
    if (s = fgs::ReadParameterTable(FLAGS_truth_biases, &truth_biases, &cov);
        !s.ok())
      return Fail(s);
  }
  // Found before any work, so that a run does not fail at its end.
  std::string plot_tool;
  if (!FLAGS_plot_dir.empty()) {
    struct stat st;
    if (stat(FLAGS_plot_dir.c_str(), &st) == 0 && !S_ISDIR(st.st_mode)) {
      return Fail(fgs::Status::Error("--plot_dir: " + FLAGS_plot_dir +
                                     " exists and is not a folder"));
    }
    if (s = FindPlotTool(&plot_tool); !s.ok()) return Fail(s);
    if (access(kPython, X_OK) != 0) {
      return Fail(fgs::Status::Error(std::string("--plot_dir: ") + kPython +
                                     " is not there (install python3, "
                                     "python3-numpy, python3-matplotlib)"));
    }
  }
  fgs::Setup setup;
  const bool has_setup = !FLAGS_setup.empty();
  if (has_setup) {
    if (s = fgs::LoadSetup(FLAGS_setup, &setup); !s.ok()) return Fail(s);
  }
  fgs::StateTable estimates, truth;
  if (s = fgs::ReadStateTable(FLAGS_estimates, -1, &estimates); !s.ok())
    return Fail(s);
  if (has_setup) {
    s = fgs::CheckStateTableAgainstSetup(estimates, /*is_truth=*/false, setup);
    if (!s.ok()) return Fail(s);
  }
  if (s = fgs::ReadStateTable(FLAGS_truth, estimates.dim, &truth); !s.ok())
    return Fail(s);
  if (has_setup) {
    s = fgs::CheckStateTableAgainstSetup(truth, /*is_truth=*/true, setup);
    if (!s.ok()) return Fail(s);
  }
  fgs::EvaluateOptions options;
  options.time_tolerance = FLAGS_time_tolerance;
  fgs::Evaluation ev;
  if (s = fgs::EvaluateEstimates(estimates, truth, options, &ev); !s.ok())
    return Fail(s);
  std::string report = fgs::FormatEvaluation(ev, options);
  if (!biases.empty()) {
    std::vector<fgs::ParameterScore> scores;
    int truth_only = 0;
    s = fgs::ScoreParameters(biases, truth_biases, FLAGS_time_tolerance,
                             &scores, &truth_only);
    if (!s.ok())
      return Fail(fgs::Status::Error(FLAGS_biases + ": " + s.message()));
    report += fgs::FormatParameterScores(scores, truth_only);
  }
  std::fputs(report.c_str(), stdout);
  if (!FLAGS_plot_dir.empty()) {
    std::vector<std::string> args = {"--estimates=" + FLAGS_estimates,
                                     "--truth=" + FLAGS_truth,
                                     "--out_dir=" + FLAGS_plot_dir};
    if (!FLAGS_setup.empty()) args.push_back("--setup=" + FLAGS_setup);
    if (s = RunPlotTool(plot_tool, args); !s.ok()) return Fail(s);
  }
  return 0;
}
