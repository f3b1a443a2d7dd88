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
//   BM_CalibrateProcess/logs:L/seconds:S/ranks:R/threads:T   the whole
//       fgs_calibrate process on those logs as files (--logs=@list),
//       ranks 0: one process with --threads T; else mpirun -np R (an MPI
//       build), each rank on T threads. Counters: the largest and the
//       summed peak resident set of the ranks (/usr/bin/time), in MB.
//
//   build/bench/fleet_bench
//   build/bench/fleet_bench --benchmark_filter=CalibrateProcess/logs:200
//       (memory per rank: 200 logs of 10 000 rows)

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <tuple>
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

// The logs of a setup, simulated once per size into a temporary folder with
// a list file logs.txt: data/turn's, or data/radar's with a true gnss offset
// of (1.2, -0.8) to calibrate (its setup, without the truth, is the
// folder's setup.yaml). Removed at exit.
struct Fleet {
  Setup setup;
  PathList logs;
  std::string dir;
};

enum class FleetSetup { kTurn, kRadar };

const Fleet& MakeFleet(FleetSetup which, int num_logs, double seconds) {
  using Key = std::tuple<FleetSetup, int, double>;
  static struct Fleets {
    std::vector<std::pair<Key, std::unique_ptr<Fleet>>> made;
    ~Fleets() {
      for (auto& [key, fleet] : made) {
        std::error_code ignored;
        std::filesystem::remove_all(fleet->dir, ignored);
      }
    }
  } fleets;
  const Key key{which, num_logs, seconds};
  for (const auto& [k, fleet] : fleets.made) {
    if (k == key) return *fleet;
  }
  auto fleet = std::make_unique<Fleet>();
  const bool turn = which == FleetSetup::kTurn;
  const std::string setup_path = std::string(FGS_SOURCE_DIR) + "/data/" +
                                 (turn ? "turn" : "radar") + "/setup.yaml";
  const Status s = LoadSetup(setup_path, &fleet->setup);
  if (!s.ok()) std::fprintf(stderr, "%s\n", s.message().c_str());
  if (!turn) {
    for (SensorSpec& sensor : fleet->setup.sensors) {
      if (sensor.name != "gnss") continue;
      sensor.bias.has_true_value = true;
      sensor.bias.true_value = Eigen::Vector2d(1.2, -0.8);
    }
  }
  char tmpl[] = "/tmp/fgs_fleet_bench_XXXXXX";
  fleet->dir = mkdtemp(tmpl);
  fleet->logs.flag = "logs";
  std::ofstream list(fleet->dir + "/logs.txt");
  const int first_seed = turn ? 100 : 1;
  for (int i = 0; i < num_logs; ++i) {
    Simulation sim;
    if (!Simulate(fleet->setup, seconds, first_seed + i, &sim).ok()) continue;
    const std::string name = "log" + std::to_string(i + 1) + ".csv";
    const std::string path = fleet->dir + "/" + name;
    if (!WriteLog(path, fleet->setup, sim.rows).ok()) continue;
    fleet->logs.paths.push_back(path);
    fleet->logs.list_files.push_back("");
    fleet->logs.lines.push_back(i + 1);
    list << name << "\n";
  }
  if (!turn) {
    std::filesystem::copy_file(setup_path, fleet->dir + "/setup.yaml");
  }
  fleets.made.push_back({key, std::move(fleet)});
  return *fleets.made.back().second;
}

void BM_SmoothMany(benchmark::State& state) {
  const Fleet& fleet = MakeFleet(
      FleetSetup::kTurn, static_cast<int>(state.range(0)), state.range(1));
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

void BM_Calibrate(benchmark::State& state) {
  const Fleet& fleet =
      MakeFleet(FleetSetup::kRadar, static_cast<int>(state.range(0)),
                static_cast<double>(state.range(1)));
  const Setup& setup = fleet.setup;  // its true_value is the simulator's only
  static std::vector<CalibrationLog> logs;
  static std::string loaded;
  if (loaded != fleet.dir) {
    const Status s = LoadCalibrationLogs(setup, fleet.logs.paths, {}, &logs);
    if (!s.ok()) std::fprintf(stderr, "%s\n", s.message().c_str());
    loaded = fleet.dir;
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

void BM_CalibrateProcess(benchmark::State& state) {
  const std::string& dir =
      MakeFleet(FleetSetup::kRadar, static_cast<int>(state.range(0)),
                static_cast<double>(state.range(1)))
          .dir;
  const int ranks = static_cast<int>(state.range(2));
  const std::string threads = std::to_string(state.range(3));
  const std::string program = std::string(FGS_BINARY_DIR) + "/fgs_calibrate";
  const std::string args = " --setup=" + dir + "/setup.yaml --logs=@" + dir +
                           "/logs.txt --out=" + dir + "/cal.yaml --quiet" +
                           " --threads=" + threads + " > /dev/null 2>&1";
  // Each rank's peak resident set into rss.RANK.
  const std::string timed = "/usr/bin/time -f %M -o " + dir + "/rss.";
  std::string command;
  if (ranks == 0) {
    command = timed + "0 " + program + args;
  } else {
    command =
        "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 "
        "OMPI_MCA_btl=self,vader mpirun --oversubscribe -np " +
        std::to_string(ranks) + " sh -c '" + timed +
        "$OMPI_COMM_WORLD_RANK \"$0\" \"$@\"' " + program + args;
  }
  for (auto _ : state) {
    if (std::system(command.c_str()) != 0) {
      state.SkipWithError(("failed: " + command).c_str());
      break;
    }
  }
  double largest = 0.0, sum = 0.0;
  for (int r = 0; r < std::max(ranks, 1); ++r) {
    std::ifstream in(dir + "/rss." + std::to_string(r));
    double kb = 0.0;
    in >> kb;
    largest = std::max(largest, kb / 1024.0);
    sum += kb / 1024.0;
  }
  state.counters["rank_peak_MB"] = largest;
  state.counters["ranks_peak_sum_MB"] = sum;
}

BENCHMARK(BM_CalibrateProcess)
    ->ArgNames({"logs", "seconds", "ranks", "threads"})
    ->Args({20, 5000, 0, 1})
    ->Args({20, 5000, 0, 2})
    ->Args({20, 5000, 1, 1})
    ->Args({20, 5000, 2, 1})
    ->Args({200, 3333, 1, 1})
    ->Args({200, 3333, 2, 1})
    ->Iterations(1)
    ->UseRealTime()
    ->Unit(benchmark::kSecond);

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
