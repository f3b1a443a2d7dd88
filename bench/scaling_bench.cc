// The batch smoother's scaling (docs/performance.md, "Scaling", the table
// tools/performance_table.py writes): SmoothLog, what fgs_smooth runs (graph
// build, EKF + RTS start, the solver core, every marginal covariance or
// none), on simulated logs of N states, and in the same run its baseline on
// the same log:
//
//   workload 0  cv + gnss (1 Hz;                  baseline: RunKalmanRts
//               bench/setups/cv_gnss.yaml)
//   workload 1  cv + gnss + range_bearing radar    baseline: RunKalmanRts on
//               (1 Hz, the same times;             its cv + gnss rows
//               bench/setups/cv_gnss_radar.yaml)
//   workload 2  ct: data/turn's setup (yaw rate   baseline: the EKF + RTS
//               with a random-walk bias at 10 Hz,   pass (InitializeStates;
//               speed at 5 Hz, gnss at 1 Hz)        the graph built untimed)
//               simulated with a reversion time of 120 s (problems/
//               simulator.h): the speed and turn rate stay a vehicle's at
//               every length (the random walk's turn rate wanders to 18
//               rad/s over 10^5 s; docs/performance.md)
//
//   BM_Scaling/workload:W/log10_states:E/covariances:C
//
// Counters: smooth_cpu_s and baseline_cpu_s (this thread's CPU time), the
// ratio of the two, peak_MB (the process's peak resident set during
// SmoothLog beyond what it held before: bench/peak_memory.h) and per state,
// the iterations, and converged (1 or 0: a log that stops at the iteration
// ceiling is reported, not hidden).
//
//   build/bench/scaling_bench [--benchmark_filter=...]

#include <time.h>

#include <cstdio>
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include "bench/bench_setups.h"
#include "bench/peak_memory.h"
#include "benchmark/benchmark.h"
#include "problems/factor_graph.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/batch_smoother.h"
#include "solver/initializer.h"
#include "tests/kalman_rts.h"

namespace fgs {
namespace {

// The cv + gnss part of a setup and its rows (the Kalman/RTS baseline).
void GnssPart(const Setup& setup, const std::vector<Measurement>& rows,
              Setup* gnss_setup, std::vector<Measurement>* gnss_rows) {
  *gnss_setup = setup;
  gnss_setup->sensors.resize(1);
  gnss_rows->clear();
  for (const Measurement& m : rows) {
    if (m.sensor == 0) gnss_rows->push_back(m);
  }
}

double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

struct Log {
  Setup setup;
  std::vector<Measurement> rows;
};

constexpr double kCtReversionTime = 120.0;  // seconds

// The log of a workload with about `states` states, simulated once.
const Log& CachedLog(int workload, int states) {
  static std::map<std::pair<int, int>, Log>* cache =
      new std::map<std::pair<int, int>, Log>;
  auto it = cache->find({workload, states});
  if (it != cache->end()) return it->second;
  Log log;
  Status s;
  double duration = states - 1;  // 1 Hz
  if (workload == 2) {
    s = LoadSetup(std::string(FGS_SOURCE_DIR) + "/data/turn/setup.yaml",
                  &log.setup);
    duration = (states - 1) / 10.0;  // the gyro's 10 Hz
  } else {
    log.setup = LoadBenchSetup(workload == 0 ? "cv_gnss" : "cv_gnss_radar");
  }
  SimulationOptions options;
  if (workload == 2) options.reversion_time = kCtReversionTime;
  Simulation sim;
  if (s.ok()) s = Simulate(log.setup, duration, 7, options, &sim);
  if (!s.ok()) std::fprintf(stderr, "scaling_bench: %s\n", s.message().c_str());
  log.rows = std::move(sim.rows);
  return cache->emplace(std::make_pair(workload, states), std::move(log))
      .first->second;
}

// The baseline's CPU time on the log.
double Baseline(int workload, const Log& log, benchmark::State& state) {
  if (workload == 2) {
    FactorGraph graph;
    const Status s = BuildFactorGraph(log.setup, log.rows, "bench.csv", &graph);
    if (!s.ok()) state.SkipWithError(s.message().c_str());
    const double start = CpuSeconds();
    InitializeStates(InitialGuess::kSmoother, &graph);
    return CpuSeconds() - start;
  }
  Setup setup;
  std::vector<Measurement> rows;
  GnssPart(log.setup, log.rows, &setup, &rows);
  KalmanResult result;
  const double start = CpuSeconds();
  const Status s = RunKalmanRts(setup, rows, &result);
  const double seconds = CpuSeconds() - start;
  if (!s.ok()) state.SkipWithError(s.message().c_str());
  return seconds;
}

void BM_Scaling(benchmark::State& state) {
  const int workload = static_cast<int>(state.range(0));
  int states = 1;
  for (int e = 0; e < state.range(1); ++e) states *= 10;
  const Log& log = CachedLog(workload, states);
  SmootherOptions options;
  options.compute_covariances = state.range(2) != 0;
  options.allow_unconverged = true;  // reported in `converged`
  double smooth = 0.0, baseline = 0.0, peak_kb = 0.0;
  SmootherResult result;
  int runs = 0;
  for (auto _ : state) {
    result = SmootherResult();
    const double before_kb = ResetPeak();
    const double start = CpuSeconds();
    const Status s =
        SmoothLog(log.setup, log.rows, "bench.csv", options, &result);
    smooth += CpuSeconds() - start;
    peak_kb = std::max(peak_kb, StatusKb("VmHWM") - before_kb);
    if (!s.ok()) {
      state.SkipWithError(s.message().c_str());
      break;
    }
    baseline += Baseline(workload, log, state);
    ++runs;
  }
  if (runs == 0) return;
  state.counters["states"] = result.num_states;
  state.counters["smooth_cpu_s"] = smooth / runs;
  state.counters["baseline_cpu_s"] = baseline / runs;
  state.counters["ratio"] = smooth / baseline;
  state.counters["peak_MB"] = peak_kb / 1024.0;
  state.counters["bytes_per_state"] = peak_kb * 1024.0 / result.num_states;
  state.counters["iterations"] = result.iterations;
  state.counters["converged"] = result.converged ? 1 : 0;
}

void Sizes(benchmark::internal::Benchmark* b) {
  for (int workload : {0, 1, 2}) {
    for (int e : {3, 4, 5, 6}) {
      for (int covariances : {1, 0}) b->Args({workload, e, covariances});
    }
  }
}

BENCHMARK(BM_Scaling)
    ->ArgNames({"workload", "log10_states", "covariances"})
    ->Apply(Sizes)
    ->Unit(benchmark::kSecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

}  // namespace
}  // namespace fgs

BENCHMARK_MAIN();
