// The batch smoother against the project's Kalman/RTS smoother, in one run.
//
//   BM_SmoothLog         fgs::SmoothLog on cv + gnss_position + range_bearing
//                        (both at 1 Hz, the same times), every marginal
//                        covariance: the whole job, as fgs_smooth does it
//                        (--solver=fgs, the solver core; counters
//                        `iterations`, step attempts, and `linearizations`).
//   BM_SmoothLogCeres    the same with Ceres's Levenberg-Marquardt
//                        (--solver=ceres).
//   BM_KalmanRts         fgs::RunKalmanRts on cv + gnss_position (1 Hz).
//   BM_Phase*            SmoothLog's phases one by one, each on a fresh copy
//                        of the previous phases' output (only the phase is
//                        timed): graph build, initial guess (EKF + RTS), and
//                        then either the solver core from the guess with
//                        every covariance (solve_stages.h; the fgs path), or
//                        Ceres's solve (counter `iterations`) and the core's
//                        polish + block QR + selected inverse after it (the
//                        Ceres path); and freeing the graph (its problem and
//                        cost functions) after the fgs path.
//
// The argument is the number of states (the prior's and one a second). The
// measurements are made here, in memory: the truth steps by the exact cv
// transition and process noise (what fgs_simulate draws, without its fine
// grid, which would take seconds at this length), the sensors add their
// noise. After the runs the program prints the ratio of the medians (or of
// the single runs) of BM_SmoothLog and BM_KalmanRts at each size.
//
//   build-perf/batch_bench --benchmark_repetitions=5
//
// FGS_BENCH_STATES=N sets another number of states (e.g. for callgrind);
// FGS_BENCH_CERES_REPORT=1 prints Ceres's full report of each solve;
// FGS_BENCH_PROGRESS=1 prints SmoothLog's progress lines (every iteration,
// stderr).

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Cholesky"
#include "bench/bench_setups.h"
#include "benchmark/benchmark.h"
#include "factors/cv_motion_factor.h"
#include "problems/factor_graph.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "solver/batch_smoother.h"
#include "solver/ceres_solve.h"
#include "solver/core/block_qr.h"
#include "solver/core/linearizer.h"
#include "solver/core/progress.h"
#include "solver/core/trust_region.h"
#include "solver/initializer.h"
#include "solver/solve_stages.h"
#include "tests/kalman_rts.h"

namespace fgs {
namespace {

// The setups, bench/setups/NAME.yaml.
constexpr char kRadarSetup[] = "cv_gnss_radar";
constexpr char kGnssSetup[] = "cv_gnss";

struct Problem {
  Setup setup;
  std::vector<Measurement> rows;
};

// num_states states: t = 0 (the prior) and t = 1, 2, ... s, every sensor
// reporting at each of those seconds.
Problem MakeProblem(const char* setup_name, int num_states, uint64_t seed) {
  Problem p;
  p.setup = LoadBenchSetup(setup_name);
  const Setup& setup = p.setup;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  auto draw = [&](const Eigen::MatrixXd& cov) {
    Eigen::VectorXd n(cov.rows());
    for (int i = 0; i < n.size(); ++i) n[i] = normal(rng);
    return Eigen::VectorXd(cov.llt().matrixL() * n);
  };
  const Eigen::Matrix4d F = CvMotionFactor::Transition(1.0);
  const Eigen::MatrixXd Q =
      CvMotionFactor::ProcessNoise(1.0, setup.motion_noise[0]);
  Eigen::VectorXd x = setup.prior_mean + draw(setup.prior_cov);
  p.rows.reserve(static_cast<size_t>(num_states) * setup.sensors.size());
  for (int k = 1; k < num_states; ++k) {
    x = F * x + draw(Q);
    for (int si = 0; si < static_cast<int>(setup.sensors.size()); ++si) {
      const SensorSpec& spec = setup.sensors[si];
      Measurement m;
      m.t = k;
      m.sensor = si;
      m.dim = spec.type->dim;
      m.line = static_cast<int>(p.rows.size()) + 1;
      SensorContext context;
      context.position[0] = spec.position[0];
      context.position[1] = spec.position[1];
      const double* xs[] = {x.data()};
      double h[2] = {0.0, 0.0};
      spec.type->predict(setup.motion->index, xs, context, h);
      const Eigen::VectorXd noise = draw(spec.R);
      for (int i = 0; i < m.dim; ++i) {
        m.y[i] = h[i] + noise[i];
        if (spec.type->is_angle[i]) m.y[i] = WrapAngle(m.y[i]);
      }
      p.rows.push_back(m);
    }
  }
  return p;
}

const Problem& CachedProblem(const char* setup_name, int num_states) {
  static std::map<std::pair<const char*, int>, Problem> cache;
  auto it = cache.find({setup_name, num_states});
  if (it == cache.end()) {
    it = cache
             .emplace(std::make_pair(setup_name, num_states),
                      MakeProblem(setup_name, num_states, 7))
             .first;
  }
  return it->second;
}

void CheckOk(benchmark::State& state, const Status& s) {
  if (!s.ok()) state.SkipWithError(s.message().c_str());
}

// SmoothLog's progress lines on stderr with FGS_BENCH_PROGRESS, else none.
Progress* BenchProgress() {
  static Progress* progress =
      std::getenv("FGS_BENCH_PROGRESS") != nullptr
          ? new Progress(
                [](const std::string& line) {
                  std::fprintf(stderr, "%s\n", line.c_str());
                },
                0.0)
          : nullptr;
  return progress;
}

void RunSmoothLog(benchmark::State& state, BatchSolver solver) {
  const Problem& p =
      CachedProblem(kRadarSetup, static_cast<int>(state.range(0)));
  SmootherOptions options;
  options.solver = solver;
  options.progress = BenchProgress();
  double iterations = 0.0, linearizations = 0.0;
  for (auto _ : state) {
    SmootherResult result;
    CheckOk(state, SmoothLog(p.setup, p.rows, "bench.csv", options, &result));
    if (!result.converged) state.SkipWithError("not converged");
    iterations = result.iterations;
    linearizations = result.linearizations;
    benchmark::DoNotOptimize(result.P.back().data());
  }
  state.counters["iterations"] = iterations;
  state.counters["linearizations"] = linearizations;
  state.counters["states"] = static_cast<double>(state.range(0));
}

void BM_SmoothLog(benchmark::State& state) {
  RunSmoothLog(state, BatchSolver::kCore);
}
void BM_SmoothLogCeres(benchmark::State& state) {
  RunSmoothLog(state, BatchSolver::kCeres);
}

void BM_KalmanRts(benchmark::State& state) {
  const Problem& p =
      CachedProblem(kGnssSetup, static_cast<int>(state.range(0)));
  for (auto _ : state) {
    KalmanResult result;
    CheckOk(state, RunKalmanRts(p.setup, p.rows, &result));
    benchmark::DoNotOptimize(result.smoothed_P.back().data());
  }
  state.counters["states"] = static_cast<double>(state.range(0));
}

// The phases, as SmoothLog runs them. Each iteration rebuilds what the phase
// needs untimed.
enum class Phase {
  kBuild,
  kInitialGuess,
  kCoreSolve,
  kCeresSolve,
  kCovariance,
  kTeardown
};

// The staged solve of SmoothLog (states, then everything: one stage here,
// there are no constant parameters) by the core, with every covariance.
Status CoreSolve(FactorGraph* graph, StagedSolveResult* result) {
  StagedSolveOptions so;
  so.compute_covariances = true;
  return SolveInStages(graph->problem, graph->OrderedBlocks(false),
                       graph->OrderedBlocks(true), so, result);
}

void RunPhase(benchmark::State& state, Phase phase) {
  const Problem& p =
      CachedProblem(kRadarSetup, static_cast<int>(state.range(0)));
  const SmootherOptions options;
  double iterations = 0.0, linearizations = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    auto graph = std::make_unique<FactorGraph>();
    if (phase != Phase::kBuild) {
      CheckOk(state,
              BuildFactorGraph(p.setup, p.rows, "bench.csv", graph.get()));
      if (phase != Phase::kInitialGuess) {
        InitializeStates(options.initial_guess, graph.get());
      }
    }
    ceres::Solver::Summary summary;
    if (phase == Phase::kCovariance) {
      CheckOk(state, SolveWithCeres(graph->problem, graph->OrderedBlocks(),
                                    CeresSolveOptions(), &summary));
    }
    if (phase == Phase::kTeardown) {
      StagedSolveResult solved;
      CheckOk(state, CoreSolve(graph.get(), &solved));
    }
    state.ResumeTiming();
    switch (phase) {
      case Phase::kBuild:
        CheckOk(state,
                BuildFactorGraph(p.setup, p.rows, "bench.csv", graph.get()));
        break;
      case Phase::kInitialGuess:
        InitializeStates(options.initial_guess, graph.get());
        break;
      case Phase::kCoreSolve: {
        // The fgs path: the solver core from the initial guess, with every
        // covariance (SmoothLog's limits).
        StagedSolveResult solved;
        CheckOk(state, CoreSolve(graph.get(), &solved));
        if (!solved.converged) state.SkipWithError("the core did not converge");
        iterations = solved.iterations;
        linearizations = solved.linearizations;
        benchmark::DoNotOptimize(solved.covariances.back().data());
        break;
      }
      case Phase::kCeresSolve:
        CheckOk(state, SolveWithCeres(graph->problem, graph->OrderedBlocks(),
                                      CeresSolveOptions(), &summary));
        iterations = static_cast<double>(summary.iterations.size()) - 1.0;
        if (std::getenv("FGS_BENCH_CERES_REPORT") != nullptr) {
          std::fprintf(stderr, "%s\n", summary.FullReport().c_str());
        }
        break;
      case Phase::kTeardown:
        break;
      case Phase::kCovariance: {
        // After Ceres: the core from its answer (linearise, block QR, the
        // convergence test) and the selected inverse.
        const Ordering ordering(*graph->problem, graph->OrderedBlocks());
        TrustRegionSummary core;
        std::unique_ptr<BlockQr> qr;
        CheckOk(state, Minimize(graph->problem, ordering, TrustRegionOptions(),
                                &core, &qr));
        if (!core.converged() || qr == nullptr) {
          state.SkipWithError("the core did not settle after Ceres");
          break;
        }
        std::vector<Eigen::MatrixXd> covs;
        qr->MarginalCovariances(&covs);
        linearizations = core.linearizations;
        benchmark::DoNotOptimize(covs.back().data());
        break;
      }
    }
    if (phase == Phase::kTeardown) {
      graph.reset();  // the graph after the fgs path, freed
    } else {
      state.PauseTiming();
      graph.reset();  // the teardown is not part of the other phases
      state.ResumeTiming();
    }
  }
  if (phase == Phase::kCeresSolve) state.counters["iterations"] = iterations;
  if (phase == Phase::kCoreSolve) {
    state.counters["iterations"] = iterations;
    state.counters["linearizations"] = linearizations;
  }
  if (phase == Phase::kCovariance) {
    state.counters["linearizations"] = linearizations;
  }
}

void BM_PhaseBuildGraph(benchmark::State& state) {
  RunPhase(state, Phase::kBuild);
}
void BM_PhaseInitialGuess(benchmark::State& state) {
  RunPhase(state, Phase::kInitialGuess);
}
void BM_PhaseTeardown(benchmark::State& state) {
  RunPhase(state, Phase::kTeardown);
}
void BM_PhaseCoreSolve(benchmark::State& state) {
  RunPhase(state, Phase::kCoreSolve);
}
void BM_PhaseCeresSolve(benchmark::State& state) {
  RunPhase(state, Phase::kCeresSolve);
}
void BM_PhaseCovariances(benchmark::State& state) {
  RunPhase(state, Phase::kCovariance);
}

// The number of states: 100 000, or $FGS_BENCH_STATES (smaller sizes for
// profiling).
int NumStates() {
  const char* env = std::getenv("FGS_BENCH_STATES");
  return env != nullptr && std::atoi(env) > 1 ? std::atoi(env) : 100000;
}

void RegisterAll() {
  const int n = NumStates();
  const std::vector<std::pair<const char*, void (*)(benchmark::State&)>> all = {
      {"BM_SmoothLog", BM_SmoothLog},
      {"BM_SmoothLogCeres", BM_SmoothLogCeres},
      {"BM_KalmanRts", BM_KalmanRts},
      {"BM_PhaseBuildGraph", BM_PhaseBuildGraph},
      {"BM_PhaseInitialGuess", BM_PhaseInitialGuess},
      {"BM_PhaseCoreSolve", BM_PhaseCoreSolve},
      {"BM_PhaseTeardown", BM_PhaseTeardown},
      {"BM_PhaseCeresSolve", BM_PhaseCeresSolve},
      {"BM_PhaseCovariances", BM_PhaseCovariances},
  };
  for (const auto& [name, fn] : all) {
    benchmark::RegisterBenchmark(name, fn)
        ->Arg(n)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
}

// Prints the console report and remembers the real time of each run, the
// medians when there are repetitions.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  RatioReporter()
      : ConsoleReporter(isatty(fileno(stdout)) ? OO_ColorTabular : OO_Tabular) {
  }

  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& run : runs) {
      if (run.error_occurred) continue;
      const std::string family = run.run_name.function_name;
      const std::string key = family + "/" + run.run_name.args;
      const Times t = {run.GetAdjustedRealTime(), run.GetAdjustedCPUTime()};
      if (run.run_type == Run::RT_Aggregate) {
        if (run.aggregate_name == "median") median_[key] = t;
      } else {
        single_[key] = t;
      }
    }
  }

  void PrintRatios() const {
    const auto& all = median_.empty() ? single_ : median_;
    for (const auto& [key, batch] : all) {
      if (key.rfind("BM_SmoothLog/", 0) != 0) continue;
      const std::string args = key.substr(std::string("BM_SmoothLog/").size());
      const auto rts = all.find("BM_KalmanRts/" + args);
      if (rts == all.end() || rts->second.real <= 0.0 || rts->second.cpu <= 0.0)
        continue;
      std::printf(
          "ratio SmoothLog / KalmanRts at %s states (%s): %.1f in real time, "
          "%.1f in CPU time\n",
          args.c_str(), median_.empty() ? "single runs" : "medians",
          batch.real / rts->second.real, batch.cpu / rts->second.cpu);
      const auto ceres = all.find("BM_SmoothLogCeres/" + args);
      if (ceres != all.end()) {
        std::printf(
            "ratio SmoothLog (--solver=ceres) / KalmanRts: %.1f in real time, "
            "%.1f in CPU time\n",
            ceres->second.real / rts->second.real,
            ceres->second.cpu / rts->second.cpu);
      }
      // The phases' share of SmoothLog on each path; the rest is
      // OrderedBlocks, the result's assembly, memory effects (and, on the
      // Ceres path, the graph's teardown).
      auto rest = [&](const char* name, const Times& whole,
                      std::vector<const char*> phases) {
        Times sum;
        for (const char* phase : phases) {
          const auto it = all.find(phase + args);
          if (it == all.end()) return;
          sum.real += it->second.real;
          sum.cpu += it->second.cpu;
        }
        std::printf(
            "%s: phases sum to %.0f ms real, %.0f ms CPU; the rest: %.0f ms "
            "real, %.0f ms CPU\n",
            name, sum.real, sum.cpu, whole.real - sum.real,
            whole.cpu - sum.cpu);
      };
      rest("SmoothLog (fgs)", batch,
           {"BM_PhaseBuildGraph/", "BM_PhaseInitialGuess/",
            "BM_PhaseCoreSolve/", "BM_PhaseTeardown/"});
      if (ceres != all.end()) {
        rest("SmoothLog (ceres)", ceres->second,
             {"BM_PhaseBuildGraph/", "BM_PhaseInitialGuess/",
              "BM_PhaseCeresSolve/", "BM_PhaseCovariances/"});
      }
    }
  }

 private:
  struct Times {
    double real = 0.0;
    double cpu = 0.0;
  };
  std::map<std::string, Times> median_, single_;
};

}  // namespace
}  // namespace fgs

int main(int argc, char** argv) {
  fgs::RegisterAll();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  fgs::RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  reporter.PrintRatios();
  benchmark::Shutdown();
  return 0;
}
