// Monte-Carlo consistency and accuracy of the batch smoother on the example
// scenarios data/{gnss,radar,turn,beacons}/setup.yaml.
//
// Each run simulates the setup with its own seed (fgs::Simulate), smooths the
// rows with the default options (fgs::SmoothLog) and compares the smoothed
// states and biases with the truth.
//
// Consistency. Within one run the errors of neighbouring states are strongly
// correlated (they share most of their measurements), so the mean NEES over
// all states of all runs does NOT have the chi2(N n)/N interval of N
// independent states: that interval would be far too narrow. Runs, however,
// are independent. The test therefore takes from each run the NEES of ONE
// state, at an index drawn uniformly from a random generator seeded apart
// from the simulation (so the choice is independent of the errors). Under a
// consistent estimator each of these M values is chi2(n), independent, and
// their mean is chi2(M n) / M: it must lie in the 99.9 % interval
// [chi2_0.0005(M n), chi2_0.9995(M n)] / M. (99.9 %, not 95 %: the suite
// makes about 15 such checks over the scenarios, and at 95 % each one of
// them would fail by chance in about half of all runs.)
// The same holds exactly for a constant bias (one estimate per run) and for
// the last state of a random-walk bias (the simulator reports the true bias at
// the sensor's last row).
//
// A second, narrower check uses every state: the per-run mean NEES over all
// states, m_j, is one value per run, the m_j are independent and identically
// distributed with expectation n under consistency (whatever the correlation
// inside a run), so their mean must lie within 3.29 standard errors of n, the
// standard error estimated from the spread of the m_j between runs (central
// limit theorem over M = 100 runs).
//
// Printed for diagnosis only: the per-component averages e_i^2 / P_ii, the
// seeds of runs whose mean NEES exceeds 2 n, and the fraction of time steps
// whose mean over the runs lies inside the chi2(M n)/M interval (not asserted:
// neighbouring steps are correlated, so that fraction scatters far more than
// a binomial one).
//
// Accuracy. The position RMSE of the smoothed states (over every state of
// every run) must be below that of the raw measurements, which are, per
// scenario:
//   gnss:    the gnss rows' position error;
//   radar:   the position obtained by inverting each range-bearing row,
//            p = p_s + r [cos b, sin b] (the biased gnss is not a fair raw
//            position);
//   turn:    the gnss rows' position error;
//   beacons: a per-epoch least-squares trilateration from the three ranges
//            (linear solution of the differenced squared ranges, refined by
//            Gauss-Newton on the three ranges).

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <map>
#include <numeric>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "Eigen/Dense"
#include "factors/angles.h"
#include "gtest/gtest.h"
#include "problems/metrics.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/batch_smoother.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

struct Scenario {
  const char* name;
  double duration;  // seconds per run
  int runs;
  // The sensor whose bias is checked ("" for none).
  const char* bias_sensor;
};

// One run's results.
struct RunResult {
  bool ok = false;
  std::string error;
  double nees_random = 0.0;       // NEES of one state drawn at random
  std::vector<double> nees;       // NEES of every state
  Eigen::VectorXd component_sum;  // sum over states of e_i^2 / P_ii
  double position_se = 0.0;       // sum of squared position errors
  int position_count = 0;
  double raw_se = 0.0;  // the raw measurements' squared position errors
  int raw_count = 0;
  bool has_bias = false;
  double bias_nees = 0.0;
  int bias_dim = 0;
  int num_states = 0;
};

// The index of the truth state at time t (row times are state times).
int StateIndex(const Simulation& sim, double t) {
  const auto it = std::lower_bound(sim.t.begin(), sim.t.end(), t - 1e-12);
  return static_cast<int>(it - sim.t.begin());
}

// Least-squares position from ranges to known beacons.
Eigen::Vector2d Trilaterate(const std::vector<Eigen::Vector2d>& beacons,
                            const std::vector<double>& ranges) {
  // |p - b_i|^2 - |p - b_0|^2 = r_i^2 - r_0^2 is linear in p.
  const int m = static_cast<int>(beacons.size());
  Eigen::MatrixXd A(m - 1, 2);
  Eigen::VectorXd b(m - 1);
  for (int i = 1; i < m; ++i) {
    A.row(i - 1) = 2.0 * (beacons[i] - beacons[0]).transpose();
    b[i - 1] = ranges[0] * ranges[0] - ranges[i] * ranges[i] +
               beacons[i].squaredNorm() - beacons[0].squaredNorm();
  }
  Eigen::Vector2d p = A.colPivHouseholderQr().solve(b);
  for (int iter = 0; iter < 10; ++iter) {
    Eigen::MatrixXd J(m, 2);
    Eigen::VectorXd r(m);
    for (int i = 0; i < m; ++i) {
      const Eigen::Vector2d d = p - beacons[i];
      const double rho = std::max(d.norm(), 1e-9);
      J.row(i) = d.transpose() / rho;
      r[i] = ranges[i] - rho;
    }
    p += J.colPivHouseholderQr().solve(r);
  }
  return p;
}

// The raw measurements' squared position errors (see the file comment).
void RawPositionErrors(const Setup& setup, const Simulation& sim,
                       RunResult* run) {
  std::map<double, std::vector<const Measurement*>> range_epochs;
  for (const Measurement& m : sim.rows) {
    const SensorSpec& spec = setup.sensors[m.sensor];
    const std::string type = spec.type->name;
    const Eigen::VectorXd& x = sim.x[StateIndex(sim, m.t)];
    Eigen::Vector2d p;
    if (type == "gnss_position" && !spec.bias.enabled()) {
      p << m.y[0], m.y[1];
    } else if (type == "range_bearing") {
      p = spec.position +
          m.y[0] * Eigen::Vector2d(std::cos(m.y[1]), std::sin(m.y[1]));
    } else if (type == "range") {
      range_epochs[m.t].push_back(&m);
      continue;
    } else {
      continue;
    }
    run->raw_se += (p - x.head<2>()).squaredNorm();
    ++run->raw_count;
  }
  for (const auto& [t, rows] : range_epochs) {
    if (rows.size() < 3) continue;
    std::vector<Eigen::Vector2d> beacons;
    std::vector<double> ranges;
    for (const Measurement* m : rows) {
      beacons.push_back(setup.sensors[m->sensor].position);
      ranges.push_back(m->y[0]);
    }
    const Eigen::Vector2d p = Trilaterate(beacons, ranges);
    run->raw_se += (p - sim.x[StateIndex(sim, t)].head<2>()).squaredNorm();
    ++run->raw_count;
  }
}

RunResult RunOnce(const Setup& setup, const Scenario& scenario, uint64_t seed) {
  RunResult run;
  run.error = "seed " + std::to_string(seed) + ": ";
  Simulation sim;
  Status s = Simulate(setup, scenario.duration, seed, &sim);
  if (!s.ok()) {
    run.error += "simulate: " + s.message();
    return run;
  }
  SmootherResult result;
  s = SmoothLog(setup, sim.rows, "<simulated>", SmootherOptions(), &result);
  if (!s.ok()) {
    run.error += "smooth: " + s.message();
    return run;
  }
  if (result.t.size() != sim.t.size()) {
    run.error += "the smoother's states do not match the truth's";
    return run;
  }
  const int n = setup.state_dim();
  std::vector<int> all(n);
  for (int i = 0; i < n; ++i) all[i] = i;
  const int N = static_cast<int>(sim.t.size());
  run.num_states = N;
  run.component_sum = Eigen::VectorXd::Zero(n);
  run.nees.resize(N);
  for (int k = 0; k < N; ++k) {
    if (std::abs(result.t[k] - sim.t[k]) > 1e-9) {
      run.error += "state times differ";
      return run;
    }
    Eigen::VectorXd e = result.x[k] - sim.x[k];
    for (int i = 0; i < n; ++i) {
      if (setup.motion->IsAngle(i)) e[i] = WrapAngle(e[i]);
      run.component_sum[i] += e[i] * e[i] / result.P[k](i, i);
    }
    run.nees[k] = Nees(e, result.P[k], all);
    run.position_se += e.head<2>().squaredNorm();
    ++run.position_count;
  }
  // The state whose NEES enters the consistency check: drawn independently
  // of the simulation's random numbers.
  std::mt19937_64 pick(seed * 7919 + 17);
  run.nees_random =
      run.nees[std::uniform_int_distribution<int>(0, N - 1)(pick)];
  RawPositionErrors(setup, sim, &run);

  if (scenario.bias_sensor[0] != '\0') {
    const auto truth = sim.biases.find(scenario.bias_sensor);
    const ParameterEstimate* last = nullptr;
    for (const ParameterEstimate& p : result.parameters) {
      if (p.sensor == scenario.bias_sensor) last = &p;  // the latest in time
    }
    if (truth == sim.biases.end() || last == nullptr) {
      run.error += std::string("no bias for ") + scenario.bias_sensor;
      return run;
    }
    const Eigen::VectorXd e = last->value - truth->second;
    std::vector<int> comps(e.size());
    for (int i = 0; i < e.size(); ++i) comps[i] = i;
    run.has_bias = true;
    run.bias_dim = static_cast<int>(e.size());
    run.bias_nees = Nees(e, last->cov, comps);
  }
  run.ok = true;
  return run;
}

// The seed of run i.
uint64_t Seed(int i) { return 1000 + static_cast<uint64_t>(i); }

// The runs are independent: two threads take them in turn.
std::vector<RunResult> RunAll(const Setup& setup, const Scenario& scenario) {
  std::vector<RunResult> runs(scenario.runs);
  std::atomic<int> next{0};
  auto worker = [&]() {
    for (int i = next++; i < scenario.runs; i = next++) {
      runs[i] = RunOnce(setup, scenario, Seed(i));
    }
  };
  std::thread other(worker);
  worker();
  other.join();
  return runs;
}

// The 99.9 % interval of the mean of M independent chi2(d) values.
void ChiSquareInterval(int M, int d, double* low, double* high) {
  *low = ChiSquareQuantile(0.0005, M * d) / M;
  *high = ChiSquareQuantile(0.9995, M * d) / M;
}
// The two-sided 99.9 % normal quantile.
constexpr double kZ = 3.2905;

class MonteCarlo : public ::testing::TestWithParam<Scenario> {};

TEST_P(MonteCarlo, SmoothedStatesAreConsistentAndBeatRawMeasurements) {
  const Scenario& scenario = GetParam();
  fgs::Setup setup;  // (gtest's Test has a member named Setup)
  const std::string path =
      testing::SourceDir() + "/data/" + scenario.name + "/setup.yaml";
  const Status loaded = LoadSetup(path, &setup);
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  const std::vector<RunResult> all_runs = RunAll(setup, scenario);
  // Every run must smooth; the statistics below are over those that did
  // (printed for diagnosis; the test has failed already if any did not).
  std::vector<const RunResult*> runs;
  for (const RunResult& r : all_runs) {
    EXPECT_TRUE(r.ok) << r.error;
    if (r.ok) runs.push_back(&r);
  }
  ASSERT_GE(runs.size(), 2u);

  const int n = setup.state_dim();
  const int M = static_cast<int>(runs.size());
  // The assertion: one state per run, mean ~ chi2(M n) / M.
  double nees_random = 0.0;
  for (const RunResult* r : runs) nees_random += r->nees_random / M;
  double low, high;
  ChiSquareInterval(M, n, &low, &high);

  // Every state of every run: the per-run means are independent across
  // runs, so their mean has the standard error of the between-run spread
  // (asserted too, with the normal 99.9 % interval: narrower than the
  // one-state check and equally sound, the runs being independent).
  std::vector<double> run_means;
  Eigen::VectorXd component = Eigen::VectorXd::Zero(n);
  int count_all = 0;
  const int N = runs[0]->num_states;
  std::vector<double> per_step(N, 0.0);
  int per_step_runs = 0;
  for (const RunResult* r : runs) {
    double sum = 0.0;
    for (double v : r->nees) sum += v;
    run_means.push_back(sum / r->num_states);
    component += r->component_sum;
    count_all += r->num_states;
    if (r->num_states == N) {
      for (int k = 0; k < N; ++k) per_step[k] += r->nees[k];
      ++per_step_runs;
    }
  }
  component /= count_all;
  double mean_of_means = 0.0, variance = 0.0;
  for (double v : run_means) mean_of_means += v / M;
  for (double v : run_means) {
    variance += (v - mean_of_means) * (v - mean_of_means) / (M - 1);
  }
  const double standard_error = std::sqrt(variance / M);
  // Diagnostic only: the fraction of time steps whose mean over the runs
  // lies in the chi2(M n)/M interval (neighbouring steps are correlated, so
  // this fraction scatters more than a binomial one).
  double step_low, step_high;
  ChiSquareInterval(per_step_runs, n, &step_low, &step_high);
  int inside = 0;
  for (double v : per_step) {
    v /= per_step_runs;
    inside += v >= step_low && v <= step_high;
  }

  double pos_se = 0.0, raw_se = 0.0;
  int pos_n = 0, raw_n = 0;
  for (const RunResult* r : runs) {
    pos_se += r->position_se;
    pos_n += r->position_count;
    raw_se += r->raw_se;
    raw_n += r->raw_count;
  }
  const double rmse = std::sqrt(pos_se / pos_n);
  const double raw_rmse = std::sqrt(raw_se / std::max(raw_n, 1));

  std::printf("[%s] %d of %d runs of %g s smoothed, %d states each\n",
              scenario.name, M, scenario.runs, scenario.duration, N);
  for (size_t i = 0; i < all_runs.size(); ++i) {
    const RunResult& r = all_runs[i];
    if (!r.ok) continue;
    const double mean =
        std::accumulate(r.nees.begin(), r.nees.end(), 0.0) / r.num_states;
    if (mean > 2.0 * n) {
      std::printf("  run seed %llu: mean NEES %.2f (max %.2f)\n",
                  static_cast<unsigned long long>(Seed(static_cast<int>(i))),
                  mean, *std::max_element(r.nees.begin(), r.nees.end()));
    }
  }
  std::printf(
      "  NEES of one random state per run: %.4f, 99.9%% interval "
      "[%.4f, %.4f]\n",
      nees_random, low, high);
  std::printf(
      "  NEES over all states: %.4f +- %.4f (standard error from the "
      "runs), interval [%.4f, %.4f]\n",
      mean_of_means, standard_error, n - kZ * standard_error,
      n + kZ * standard_error);
  std::printf("  per component mean e_i^2 / P_ii:");
  for (int i = 0; i < n; ++i) std::printf(" %.4f", component[i]);
  std::printf("\n  time steps whose mean over runs is inside: %.1f %%\n",
              100.0 * inside / N);
  std::printf("  position RMSE %.4f, raw measurements %.4f (%d positions)\n",
              rmse, raw_rmse, raw_n);

  EXPECT_GE(nees_random, low);
  EXPECT_LE(nees_random, high);
  EXPECT_LE(std::abs(mean_of_means - n), kZ * standard_error);
  EXPECT_GT(raw_n, 0);
  EXPECT_LT(rmse, raw_rmse);

  if (scenario.bias_sensor[0] != '\0') {
    double bias_nees = 0.0;
    const int d = runs[0]->bias_dim;
    for (const RunResult* r : runs) bias_nees += r->bias_nees / M;
    double blow, bhigh;
    ChiSquareInterval(M, d, &blow, &bhigh);
    std::printf("  bias %s NEES %.4f (%d dof), 99.9%% interval [%.4f, %.4f]\n",
                scenario.bias_sensor, bias_nees, d, blow, bhigh);
    EXPECT_GE(bias_nees, blow);
    EXPECT_LE(bias_nees, bhigh);
  }
  std::fflush(stdout);
}

INSTANTIATE_TEST_SUITE_P(Scenarios, MonteCarlo,
                         ::testing::Values(Scenario{"gnss", 120.0, 100, ""},
                                           Scenario{"radar", 120.0, 100,
                                                    "gnss"},
                                           Scenario{"turn", 120.0, 100, "gyro"},
                                           Scenario{"beacons", 120.0, 100, ""}),
                         [](const ::testing::TestParamInfo<Scenario>& info) {
                           return std::string(info.param.name);
                         });

}  // namespace
}  // namespace fgs
