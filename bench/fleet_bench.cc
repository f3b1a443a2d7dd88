// Fleets (docs/fleet.md), on 1 and 2 threads in the same run. The outputs
// do not depend on the thread count; the speed-up is the ratio of the two
// wall times (real time: the point is the wall clock).
//
//   BM_SmoothMany/logs:L/seconds:S/threads:T   SmoothMany (fgs_smooth
//       --logs) over L logs of data/turn's setup (ct: yaw rate with a
//       random-walk bias, wheel speed, gnss), S s each (10 rows a second)
//   BM_Calibrate/logs:L/seconds:S/threads:T    Calibrate (fgs_calibrate,
//       logs in memory) over L logs of data/radar's setup (cv, radar at
//       2 Hz, gnss with an offset to calibrate at 1 Hz), S s each (2 S + 1
//       states), without truths
//
//   build/bench/fleet_bench

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "benchmark/benchmark.h"
#include "problems/log.h"
#include "problems/path_list.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/calibrator.h"
#include "solver/smooth_many.h"

namespace fgs {
namespace {

// The logs, written once per size into a temporary folder.
struct Fleet {
  Setup setup;
  PathList logs;
  std::string dir;
};

// The fleets made, removed with their folders at exit.
struct Fleets {
  std::vector<std::pair<std::pair<int, double>, Fleet*>> made;
  ~Fleets() {
    for (auto& [key, fleet] : made) {
      std::error_code ignored;
      std::filesystem::remove_all(fleet->dir, ignored);
      delete fleet;
    }
  }
};

const Fleet& MakeFleet(int num_logs, double seconds) {
  static Fleets fleets;
  auto& made = fleets.made;
  for (const auto& [key, fleet] : made) {
    if (key.first == num_logs && key.second == seconds) return *fleet;
  }
  auto* fleet = new Fleet;
  const Status s = LoadSetup(
      std::string(FGS_SOURCE_DIR) + "/data/turn/setup.yaml", &fleet->setup);
  if (!s.ok()) std::fprintf(stderr, "%s\n", s.message().c_str());
  char tmpl[] = "/tmp/fgs_fleet_bench_XXXXXX";
  fleet->dir = mkdtemp(tmpl);
  fleet->logs.flag = "logs";
  for (int i = 0; i < num_logs; ++i) {
    Simulation sim;
    if (!Simulate(fleet->setup, seconds, 100 + i, &sim).ok()) continue;
    const std::string path = fleet->dir + "/log_" + std::to_string(i) + ".csv";
    if (!WriteLog(path, fleet->setup, sim.rows).ok()) continue;
    fleet->logs.paths.push_back(path);
    fleet->logs.list_files.push_back("");
    fleet->logs.lines.push_back(i + 1);
  }
  made.push_back({{num_logs, seconds}, fleet});
  return *fleet;
}

void BM_SmoothMany(benchmark::State& state) {
  const Fleet& fleet =
      MakeFleet(static_cast<int>(state.range(0)), state.range(1));
  SmoothManyOptions options;
  options.num_threads = static_cast<int>(state.range(2));
  options.out_dir = fleet.dir + "/out";
  std::vector<LogSmoothing> results;
  for (auto _ : state) {
    const Status s = SmoothMany(fleet.setup, fleet.logs, options, &results);
    if (!s.ok() || CountFailed(results) > 0) {
      state.SkipWithError(s.ok() ? "a log failed" : s.message().c_str());
      break;
    }
  }
  double rows = 0.0;
  for (const LogSmoothing& r : results) rows += r.rows;
  state.counters["rows_per_s"] =
      benchmark::Counter(rows, benchmark::Counter::kIsIterationInvariantRate);
}

// data/radar's setup with a true gnss offset for the simulator.
constexpr char kRadarSetup[] = R"(
state: cv
motion: {q: 0.2}
prior:
  t: 0.0
  mean: [40, -30, -2, 3]
  std: [5, 5, 2, 2]
sensors:
  radar:
    type: range_bearing
    position: [0, 0]
    std: [0.5, 0.01]
    rate: 2.0
  gnss:
    type: gnss_position
    std: [1.5, 1.5]
    bias: {model: constant, prior_std: [5, 5], true_value: [1.2, -0.8]}
    rate: 1.0
)";

void BM_Calibrate(benchmark::State& state) {
  static Setup setup;
  static std::vector<CalibrationLog> logs;
  const size_t num_logs = static_cast<size_t>(state.range(0));
  const double seconds = static_cast<double>(state.range(1));
  if (logs.size() != num_logs || logs.empty() ||
      logs[0].rows.back().t < seconds - 1.0) {
    logs.clear();
    const Status s = ParseSetup(kRadarSetup, "radar.yaml", &setup);
    if (!s.ok()) std::fprintf(stderr, "%s\n", s.message().c_str());
    for (size_t i = 0; i < num_logs; ++i) {
      Simulation sim;
      if (!Simulate(setup, seconds, 1 + i, &sim).ok()) continue;
      CalibrationLog log;
      log.path = "log" + std::to_string(i + 1) + ".csv";
      log.rows = std::move(sim.rows);
      logs.push_back(std::move(log));
    }
  }
  CalibratorOptions options;
  options.num_threads = static_cast<int>(state.range(2));
  CalibrationResult result;
  for (auto _ : state) {
    const Status s = Calibrate(setup, logs, options, &result);
    if (!s.ok()) {
      state.SkipWithError(s.message().c_str());
      break;
    }
  }
  state.counters["iterations"] = result.iterations;
  state.counters["rows_per_s"] = benchmark::Counter(
      result.num_rows, benchmark::Counter::kIsIterationInvariantRate);
}

BENCHMARK(BM_Calibrate)
    ->ArgNames({"logs", "seconds", "threads"})
    ->Args({20, 5000, 1})
    ->Args({20, 5000, 2})
    ->UseRealTime()
    ->Unit(benchmark::kSecond);

BENCHMARK(BM_SmoothMany)
    ->ArgNames({"logs", "seconds", "threads"})
    ->Args({8, 600, 1})
    ->Args({8, 600, 2})
    ->UseRealTime()
    ->Unit(benchmark::kSecond);

}  // namespace
}  // namespace fgs

BENCHMARK_MAIN();
