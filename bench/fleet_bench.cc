// Fleet smoothing (docs/fleet.md): SmoothMany, what fgs_smooth --logs runs,
// over N logs of data/turn's setup (ct: yaw rate with a random-walk bias,
// wheel speed, gnss), on 1 and 2 threads in the same run. The outputs do not
// depend on the thread count; the speed-up is the ratio of the two wall
// times (real time: the point is the wall clock).
//
//   BM_SmoothMany/logs:L/seconds:S/threads:T   L logs of S s each (10 rows
//                                              a second), T threads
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

BENCHMARK(BM_SmoothMany)
    ->ArgNames({"logs", "seconds", "threads"})
    ->Args({8, 600, 1})
    ->Args({8, 600, 2})
    ->UseRealTime()
    ->Unit(benchmark::kSecond);

}  // namespace
}  // namespace fgs

BENCHMARK_MAIN();
