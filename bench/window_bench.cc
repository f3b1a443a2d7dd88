// Per-step latency of the sliding window: one step is pushing the rows of
// one time and Process() (solve, covariances, marginalisation).
//
// Workload (the issue's): cv + gnss (with a constant bias) + range_bearing,
// data/radar/setup.yaml (radar at 2 Hz, gnss at 1 Hz), a window of 20
// states. Each step is timed by hand; the median, p99 and max over the run
// are reported as counters (microseconds). Also: the same with ceres::Solve
// every step, and the coordinated-turn scenario (data/turn) for scale.
//
//   build-*/bench/window_bench --benchmark_counters_tabular=true

#include <time.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "benchmark/benchmark.h"
#include "glog/logging.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/sliding_window.h"

namespace fgs {
namespace {

struct Workload {
  Setup setup;
  std::vector<std::vector<Measurement>> steps;  // rows by time
};

const Workload& GetWorkload(const std::string& scenario) {
  static std::map<std::string, Workload>* cache =
      new std::map<std::string, Workload>();
  auto it = cache->find(scenario);
  if (it != cache->end()) return it->second;
  Workload& w = (*cache)[scenario];
  const std::string path =
      std::string(FGS_SOURCE_DIR) + "/data/" + scenario + "/setup.yaml";
  CHECK(LoadSetup(path, &w.setup).ok()) << path;
  Simulation sim;
  CHECK(Simulate(w.setup, 2000.0, 42, &sim).ok());
  for (const Measurement& m : sim.rows) {
    if (w.steps.empty() || m.t != w.steps.back().front().t)
      w.steps.emplace_back();
    w.steps.back().push_back(m);
  }
  return w;
}

void WindowStep(benchmark::State& state, const std::string& scenario,
                WindowOptions::Solver solver) {
  const Workload& w = GetWorkload(scenario);
  WindowOptions options;
  options.states = 20;
  options.solver = solver;
  std::unique_ptr<SlidingWindow> window;
  size_t next = 0;
  using Clock = std::chrono::steady_clock;
  auto step = [&]() {
    for (const Measurement& m : w.steps[next]) CHECK(window->Push(m).ok());
    CHECK(window->Process().ok());
    ++next;
  };
  auto restart = [&]() {
    window = std::make_unique<SlidingWindow>(w.setup, options);
    CHECK(window->Process().ok());
    next = 0;
    // Fill the window before timing.
    while (next < 3 * static_cast<size_t>(options.states)) step();
  };
  restart();
  // Wall-clock time per step, and the thread's CPU time (which leaves out
  // the time the thread was preempted, on a shared machine).
  std::vector<double> seconds, cpu_seconds;
  seconds.reserve(1 << 16);
  cpu_seconds.reserve(1 << 16);
  auto thread_cpu = []() {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
  };
  for (auto _ : state) {
    if (next == w.steps.size()) restart();
    const double cpu_start = thread_cpu();
    const Clock::time_point start = Clock::now();
    step();
    const double s =
        std::chrono::duration<double>(Clock::now() - start).count();
    cpu_seconds.push_back(thread_cpu() - cpu_start);
    state.SetIterationTime(s);
    seconds.push_back(s);
  }
  auto quantile = [](std::vector<double>& v, double q) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    const size_t i =
        std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
    return v[i] * 1e6;
  };
  state.counters["median_us"] = quantile(seconds, 0.5);
  state.counters["p99_us"] = quantile(seconds, 0.99);
  state.counters["max_us"] = quantile(seconds, 1.0);
  state.counters["cpu_median_us"] = quantile(cpu_seconds, 0.5);
  state.counters["cpu_p99_us"] = quantile(cpu_seconds, 0.99);
  state.counters["cpu_max_us"] = quantile(cpu_seconds, 1.0);
  state.counters["factorizations_per_step"] =
      static_cast<double>(window->counters().iterations) /
      std::max<int64_t>(1, window->counters().steps);
}

void BM_RadarWindow20_SquareRoot(benchmark::State& state) {
  WindowStep(state, "radar", WindowOptions::Solver::kSquareRoot);
}
void BM_RadarWindow20_CeresSolve(benchmark::State& state) {
  WindowStep(state, "radar", WindowOptions::Solver::kCeres);
}
void BM_TurnWindow20_SquareRoot(benchmark::State& state) {
  WindowStep(state, "turn", WindowOptions::Solver::kSquareRoot);
}

BENCHMARK(BM_RadarWindow20_SquareRoot)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond)
    ->MinTime(2.0);
BENCHMARK(BM_RadarWindow20_CeresSolve)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond)
    ->MinTime(1.0);
BENCHMARK(BM_TurnWindow20_SquareRoot)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond)
    ->MinTime(1.0);

}  // namespace
}  // namespace fgs

BENCHMARK_MAIN();
