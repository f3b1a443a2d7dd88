// CSV speed (docs/performance.md): the log read (ReadLog: parse, check,
// sort) and the estimates written (WriteEstimates: shortest round-trip
// numbers, std::to_chars, written atomically), in rows per second.
//
//   BM_ReadLog/N         a cv log of N rows (gnss and radar alternating: 2
//                        values a row), read from a temporary file.
//   BM_WriteLog/N        the same rows written.
//   BM_WriteEstimates/N  N cv states with their covariances (15 numbers a
//                        row), written.
//
//   build/bench/csv_bench

#include <unistd.h>

#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "benchmark/benchmark.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/trajectory.h"

namespace fgs {
namespace {

constexpr char kSetup[] = R"(
state: cv
motion: {q: 0.05}
prior:
  t: 0.0
  mean: [100, 50, 1, 0.5]
  std: [5, 5, 1, 1]
sensors:
  gnss:
    type: gnss_position
    std: [1.5, 1.5]
  radar:
    type: range_bearing
    position: [0, 0]
    std: [0.5, 0.01]
)";

Setup MakeSetup() {
  Setup setup;
  const Status s = ParseSetup(kSetup, "bench.yaml", &setup);
  if (!s.ok()) std::fprintf(stderr, "%s\n", s.message().c_str());
  return setup;
}

std::vector<Measurement> MakeRows(const Setup& setup, int n) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<Measurement> rows(n);
  for (int i = 0; i < n; ++i) {
    Measurement& m = rows[i];
    m.t = 0.5 * (i + 1);
    m.sensor = i % 2;
    m.dim = 2;
    if (m.sensor == 0) {
      m.y[0] = 100 + m.t + noise(rng);
      m.y[1] = 50 + 0.5 * m.t + noise(rng);
    } else {
      m.y[0] = 150 + 0.1 * m.t + noise(rng);
      m.y[1] = 0.4 + 0.01 * noise(rng);
    }
  }
  return rows;
}

std::string TempPath(const char* what) {
  return std::string(P_tmpdir) + "/fgs_csv_bench_" + what + "_" +
         std::to_string(getpid()) + ".csv";
}

void BM_ReadLog(benchmark::State& state) {
  const Setup setup = MakeSetup();
  const int n = static_cast<int>(state.range(0));
  const std::string path = TempPath("read");
  if (!WriteLog(path, setup, MakeRows(setup, n)).ok()) {
    state.SkipWithError("cannot write the log");
    return;
  }
  std::vector<Measurement> rows;
  for (auto _ : state) {
    const Status s = ReadLog(path, setup, &rows);
    if (!s.ok()) state.SkipWithError(s.message().c_str());
    benchmark::DoNotOptimize(rows.data());
  }
  state.counters["rows_per_s"] = benchmark::Counter(
      static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  std::remove(path.c_str());
}

void BM_WriteLog(benchmark::State& state) {
  const Setup setup = MakeSetup();
  const int n = static_cast<int>(state.range(0));
  const std::vector<Measurement> rows = MakeRows(setup, n);
  const std::string path = TempPath("log");
  for (auto _ : state) {
    const Status s = WriteLog(path, setup, rows);
    if (!s.ok()) state.SkipWithError(s.message().c_str());
  }
  state.counters["rows_per_s"] = benchmark::Counter(
      static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  std::remove(path.c_str());
}

void BM_WriteEstimates(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  std::mt19937_64 rng(2);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<double> t(n);
  std::vector<Eigen::VectorXd> x(n, Eigen::VectorXd(4));
  std::vector<Eigen::MatrixXd> P(n, Eigen::MatrixXd(4, 4));
  for (int k = 0; k < n; ++k) {
    t[k] = 0.5 * k;
    for (int i = 0; i < 4; ++i) x[k][i] = 100 * noise(rng);
    Eigen::MatrixXd a =
        Eigen::MatrixXd::NullaryExpr(4, 4, [&]() { return noise(rng); });
    P[k] = a * a.transpose();
  }
  const std::string path = TempPath("estimates");
  for (auto _ : state) {
    const Status s = WriteEstimates(path, t, x, P);
    if (!s.ok()) state.SkipWithError(s.message().c_str());
  }
  state.counters["rows_per_s"] = benchmark::Counter(
      static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  std::remove(path.c_str());
}

BENCHMARK(BM_ReadLog)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WriteLog)
    ->Arg(100000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WriteEstimates)
    ->Arg(100000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace fgs

BENCHMARK_MAIN();
