// Large logs: a cv + gnss_position log of N rows (one a second) is written
// to a temporary file (fgs::WriteLog), read back (fgs::ReadLog) and smoothed
// with every marginal covariance (fgs::SmoothLog), as fgs_smooth does.
//
//   BM_LargeLog/N        N = 10^5 and 10^6 rows; one run each (seconds).
//   BM_LargeLogPhases/N  SmoothLog's phases on 10^6 rows in memory: graph
//                        build, initial guess, the solver core, covariances
//                        (the same counters, per phase: where the memory
//                        goes).
//
// Counters, per phase (write, read, smooth):
//   *_s               wall time of the phase;
//   *_peak_MB         the process's peak resident set during the phase
//                     (VmHWM from /proc/self/status, reset before the phase
//                     through /proc/self/clear_refs);
//   *_bytes_per_row   (that peak - the resident set before the phase) / N:
//                     the memory the phase needs beyond what is already
//                     held (the rows, for read and smooth), per row (freed
//                     heap is returned to the system before each phase,
//                     malloc_trim, so the runs do not inherit each other's);
//   log_MB            the log file's size.
// With gated=1 every row is gated at p = 0.999 and 1 % of the rows carry a
// 20-sigma error (the gated rows are taken out of the solve: this checks
// that it stays linear).
//
//   build/bench/large_log_bench
//
// FGS_LARGE_LOG_ROWS=N runs N rows instead (e.g. to look at one size).

#include <malloc.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "Eigen/Cholesky"
#include "bench/bench_setups.h"
#include "bench/peak_memory.h"
#include "benchmark/benchmark.h"
#include "factors/cv_motion_factor.h"
#include "problems/factor_graph.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "solver/batch_smoother.h"
#include "solver/core/block_qr.h"
#include "solver/core/linearizer.h"
#include "solver/core/trust_region.h"
#include "solver/initializer.h"

namespace fgs {
namespace {

// Times a phase and measures its peak memory beyond the resident set before
// it.
template <typename F>
void Phase(benchmark::State& state, const std::string& name, double rows,
           F&& f) {
  // Freed heap goes back to the system first, so that the resident set
  // before the phase is what is still held (glibc keeps freed memory).
  const double before_kb = ResetPeak();
  const auto start = std::chrono::steady_clock::now();
  f();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  const double peak_kb = StatusKb("VmHWM");
  state.counters[name + "_s"] = seconds;
  state.counters[name + "_peak_MB"] = peak_kb / 1024.0;
  state.counters[name + "_bytes_per_row"] =
      (peak_kb - before_kb) * 1024.0 / rows;
}

void Check(const Status& s) {
  if (!s.ok()) {
    std::fprintf(stderr, "large_log_bench: %s\n", s.message().c_str());
    std::abort();
  }
}

// n rows at t = 1, 2, ... s of a cv truth stepped by the exact transition
// and process noise; a fraction `outliers` of them 20 sigma off.
std::vector<Measurement> MakeRows(const Setup& setup, int n, double outliers) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform;
  auto draw = [&](const Eigen::MatrixXd& cov) {
    Eigen::VectorXd v(cov.rows());
    for (int i = 0; i < v.size(); ++i) v[i] = normal(rng);
    return Eigen::VectorXd(cov.llt().matrixL() * v);
  };
  const Eigen::Matrix4d F = CvMotionFactor::Transition(1.0);
  const Eigen::MatrixXd Q =
      CvMotionFactor::ProcessNoise(1.0, setup.motion_noise[0]);
  const Eigen::MatrixXd& R = setup.sensors[0].R;
  Eigen::VectorXd x = setup.prior_mean + draw(setup.prior_cov);
  std::vector<Measurement> rows(n);
  for (int k = 0; k < n; ++k) {
    x = F * x + draw(Q);
    Measurement& m = rows[k];
    m.t = k + 1;
    m.sensor = 0;
    m.dim = 2;
    const Eigen::VectorXd noise = draw(R);
    m.y[0] = x[0] + noise[0];
    m.y[1] = x[1] + noise[1];
    if (uniform(rng) < outliers) m.y[0] += 20.0 * std::sqrt(R(0, 0));
  }
  return rows;
}

void BM_LargeLog(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const bool gated = state.range(1) != 0;
  Setup setup = LoadBenchSetup("cv_gnss");
  if (gated) setup.sensors[0].gate = 0.999;
  char dir_template[] = "/tmp/fgs_large_log_XXXXXX";
  const char* dir = mkdtemp(dir_template);
  if (dir == nullptr) std::abort();
  const std::string path = std::string(dir) + "/log.csv";
  for (auto _ : state) {
    {
      std::vector<Measurement> rows = MakeRows(setup, n, gated ? 0.01 : 0.0);
      Phase(state, "write", n, [&] { Check(WriteLog(path, setup, rows)); });
    }
    std::vector<Measurement> rows;
    Phase(state, "read", n, [&] { Check(ReadLog(path, setup, &rows)); });
    if (static_cast<int>(rows.size()) != n) std::abort();
    SmootherResult result;
    Phase(state, "smooth", n, [&] {
      Check(SmoothLog(setup, rows, path, SmootherOptions(), &result));
    });
    if (!result.converged) std::abort();
    state.counters["gated_rows"] = static_cast<double>(result.gated.total());
    state.counters["iterations"] = result.iterations;  // the solver's
    state.counters["linearizations"] = result.linearizations;
  }
  std::ifstream file(path, std::ios::binary | std::ios::ate);
  state.counters["log_MB"] = static_cast<double>(file.tellg()) / 1048576.0;
  std::remove(path.c_str());
  rmdir(dir);
}

// SmoothLog's phases on the same rows, one after the other on one graph, each
// with its own time and peak (beyond what the earlier phases hold): where the
// smoother's memory goes.
void BM_LargeLogPhases(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  Setup setup = LoadBenchSetup("cv_gnss");
  const std::vector<Measurement> rows = MakeRows(setup, n, 0.0);
  for (auto _ : state) {
    FactorGraph graph;
    Phase(state, "build", n,
          [&] { Check(BuildFactorGraph(setup, rows, "large.csv", &graph)); });
    Phase(state, "guess", n,
          [&] { InitializeStates(InitialGuess::kSmoother, &graph); });
    const Ordering ordering(*graph.problem, graph.OrderedBlocks());
    TrustRegionSummary summary;
    std::unique_ptr<BlockQr> qr;
    Phase(state, "solve", n, [&] {
      Check(Minimize(graph.problem, ordering, TrustRegionOptions(), &summary,
                     &qr));
    });
    if (!summary.converged() || qr == nullptr) std::abort();
    state.counters["iterations"] = summary.iterations;
    std::vector<Eigen::MatrixXd> covs;
    Phase(state, "covariances", n, [&] { qr->MarginalCovariances(&covs); });
  }
}

void Sizes(benchmark::internal::Benchmark* b) {
  if (const char* rows = std::getenv("FGS_LARGE_LOG_ROWS")) {
    b->Args({std::atol(rows), 0});
    return;
  }
  b->Args({100000, 0})->Args({1000000, 0})->Args({1000000, 1});
}

BENCHMARK(BM_LargeLog)
    ->Apply(Sizes)
    ->ArgNames({"rows", "gated"})
    ->Iterations(1)
    ->Unit(benchmark::kSecond);
BENCHMARK(BM_LargeLogPhases)
    ->ArgName("rows")
    ->Arg(1000000)
    ->Iterations(1)
    ->Unit(benchmark::kSecond);

}  // namespace
}  // namespace fgs

BENCHMARK_MAIN();
