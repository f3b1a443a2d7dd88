// The sliding window's bias and scale estimates (SlidingWindow's
// filtered_parameters(), departed_parameters() and WindowEstimates'
// parameters; fgs_window --biases_out and --filtered_biases_out) against
// their oracles:
//
// - filtered: in a linear cv + gnss problem with a constant and a
//   random-walk bias, each filtered bias equals a textbook Kalman filter's
//   on the state augmented with the biases, to 1e-8, for windows of 1 to 10
//   states, with the rows in time order and with rows one distinct time
//   late (the filtered estimate of an inserted state);
// - fixed lag: each random-walk bias state appears once, at its time, as it
//   leaves the window or at the end, and equals the batch smoother's over the
//   rows up to the newest time when it left; at the end the constant bias is
//   the batch smoother's over the whole log (exact in a linear problem,
//   whatever the window), and a window that holds the whole log gives the
//   batch smoother's parameters, row for row;
// - fgs_window: the files parse back in fgs_smooth's format, a whole-log
//   window writes fgs_smooth's --biases_out (the same rows; nonlinear, with a
//   scale and a calibrated bias that is not reported), a random-walk bias
//   has one row per state time, and a run that fails on a bad row writes no
//   bias file and leaves an earlier one intact.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "Eigen/LU"
#include "gtest/gtest.h"
#include "problems/csv.h"
#include "problems/log.h"
#include "problems/output_file.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "problems/trajectory.h"
#include "solver/batch_smoother.h"
#include "solver/sliding_window.h"
#include "tests/augmented_kalman.h"
#include "tests/test_problems.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::Bias;
using testing::ExpectNear;
using testing::MakeLinearProblem;
using Problem = testing::LinearProblem;

// --- The oracle
// ---------------------------------------------------------------

// The oracle: tests/augmented_kalman.h.
using testing::AugmentedKalman;

std::vector<Measurement> Sorted(std::vector<Measurement> rows) {
  std::stable_sort(
      rows.begin(), rows.end(),
      [](const Measurement& a, const Measurement& b) { return a.t < b.t; });
  return rows;
}

// The rows with some moved one distinct time late: row i after row i+1,
// where row i+1 is later and no earlier row shares row i's time (else that
// time would be processed, and reported, before row i arrives).
std::vector<Measurement> SomeOneTimeLate(std::vector<Measurement> rows) {
  int moved = 0;
  for (size_t i = 1; i + 1 < rows.size(); i += 4) {
    if (rows[i - 1].t < rows[i].t && rows[i].t < rows[i + 1].t) {
      std::swap(rows[i], rows[i + 1]);
      ++moved;
    }
  }
  EXPECT_GT(moved, 10);
  return rows;
}

// --- Running the window
// ---------------------------------------------------------

struct ParameterRun {
  std::vector<WindowEstimate> filtered;
  std::vector<ParameterEstimate> filtered_parameters;
  std::vector<ParameterEstimate> departed_parameters;
  std::vector<double> departed_at;  // the newest time when each left
  std::vector<ParameterEstimate> rest;
};

// As fgs_window pushes rows: a later time completes the earlier ones.
ParameterRun RunWindow(const Problem& p, int states) {
  WindowOptions options;
  options.states = states;
  options.warn_dropped = false;
  options.parameter_estimates = true;
  SlidingWindow window(p.setup, options);
  ParameterRun run;
  auto process = [&]() {
    const Status s = window.Process();
    ASSERT_TRUE(s.ok()) << s.message();
    for (const auto& e : window.filtered()) run.filtered.push_back(e);
    for (const auto& e : window.filtered_parameters()) {
      run.filtered_parameters.push_back(e);
    }
    for (const auto& e : window.departed_parameters()) {
      run.departed_parameters.push_back(e);
      run.departed_at.push_back(window.newest_time());
    }
  };
  for (const Measurement& m : p.rows) {
    if (m.t > window.newest_time()) process();
    const Status s = window.Push(m);
    EXPECT_TRUE(s.ok()) << s.message();
  }
  process();
  std::vector<WindowEstimate> rest_states;
  const Status s = window.WindowEstimates(&rest_states, &run.rest);
  EXPECT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(window.counters().rows_dropped, 0);
  return run;
}

SmootherResult Batch(const Problem& p, double up_to) {
  std::vector<Measurement> rows;
  for (const Measurement& m : Sorted(p.rows)) {
    if (m.t <= up_to) rows.push_back(m);
  }
  SmootherOptions so;
  so.initial_guess = InitialGuess::kFilter;
  so.scale_log_det = false;  // the window maximises the joint
  SmootherResult batch;
  const Status s = SmoothLog(p.setup, rows, "log", so, &batch);
  EXPECT_TRUE(s.ok()) << s.message();
  return batch;
}

const ParameterEstimate* Find(const std::vector<ParameterEstimate>& rows,
                              const std::string& sensor, double t) {
  for (const ParameterEstimate& r : rows) {
    if (r.sensor == sensor && r.t == t) return &r;
  }
  return nullptr;
}

// g0: constant bias, g1: random-walk bias, g2: none.
Problem BiasedProblem(uint64_t seed) {
  return MakeLinearProblem(seed, {Bias::kConstant, Bias::kWalk, Bias::kNone},
                           120);
}

// --- Filtered
// -------------------------------------------------------------------

TEST(WindowBiases, FilteredBiasesEqualTheAugmentedKalmanFilter) {
  for (uint64_t seed : {1, 2, 3}) {
    for (bool late : {false, true}) {
      Problem p = BiasedProblem(seed);
      const std::vector<Measurement> sorted = p.rows;
      if (late) p.rows = SomeOneTimeLate(p.rows);
      // The oracle after all the rows at each distinct time; what the window
      // must report there: g0 once it has a row, g1 where it has one.
      struct Expected {
        double t;
        std::string sensor;
        Eigen::VectorXd value;
        Eigen::MatrixXd cov;
      };
      std::vector<Expected> expected;
      AugmentedKalman kf(p.setup);
      bool g0_seen = false;
      for (size_t i = 0; i < sorted.size(); ++i) {
        const Measurement& m = sorted[i];
        kf.Add(m);
        g0_seen = g0_seen || m.sensor == 0;
        if (i + 1 < sorted.size() && sorted[i + 1].t == m.t) continue;
        bool g1_here = false;
        for (size_t j = i + 1; j-- > 0 && sorted[j].t == m.t;) {
          g1_here = g1_here || sorted[j].sensor == 1;
        }
        if (g0_seen)
          expected.push_back({m.t, "g0", kf.bias(0), kf.bias_cov(0)});
        if (g1_here)
          expected.push_back({m.t, "g1", kf.bias(1), kf.bias_cov(1)});
      }
      for (int states : {1, 3, 10}) {
        const std::string what = "seed " + std::to_string(seed) +
                                 (late ? " late" : " in order") + " window " +
                                 std::to_string(states);
        const ParameterRun run = RunWindow(p, states);
        ASSERT_EQ(run.filtered_parameters.size(), expected.size()) << what;
        for (size_t k = 0; k < expected.size(); ++k) {
          const ParameterEstimate& got = run.filtered_parameters[k];
          const std::string at = what + " " + expected[k].sensor +
                                 " t=" + FormatDouble(expected[k].t);
          ASSERT_EQ(got.t, expected[k].t) << at;
          ASSERT_EQ(got.sensor, expected[k].sensor) << at;
          ExpectNear(got.value, expected[k].value, 1e-8, at + " value");
          ExpectNear(got.cov, expected[k].cov, 1e-8, at + " cov");
        }
      }
    }
  }
}

// --- Fixed lag and the end
// ----------------------------------------------------

TEST(WindowBiases, LaggedBiasesAreTheFixedLagSmootherAndEndAtTheBatch) {
  const Problem p = BiasedProblem(4);
  const SmootherResult batch = Batch(p, 1e300);
  // The batch smoother's rows: g0 once (at the prior's time), g1 at every
  // state time that holds one of its rows.
  std::set<double> g1_times;
  for (const Measurement& m : p.rows) {
    if (m.sensor == 1) g1_times.insert(m.t);
  }
  ASSERT_EQ(batch.parameters.size(), 1 + g1_times.size());
  for (int states : {1, 3, 10, 100000}) {
    const std::string what = "window " + std::to_string(states);
    const ParameterRun run = RunWindow(p, states);
    if (states == 100000) {
      // The window held the whole log: the batch smoother's rows, in its
      // order.
      EXPECT_TRUE(run.departed_parameters.empty());
      ASSERT_EQ(run.rest.size(), batch.parameters.size());
      for (size_t k = 0; k < run.rest.size(); ++k) {
        const ParameterEstimate& a = run.rest[k];
        const ParameterEstimate& b = batch.parameters[k];
        const std::string at =
            what + " " + b.sensor + " t=" + FormatDouble(b.t);
        ASSERT_EQ(a.sensor, b.sensor) << at;
        ASSERT_EQ(a.t, b.t) << at;
        ExpectNear(a.value, b.value, 1e-8, at + " value");
        ExpectNear(a.cov, b.cov, 1e-8, at + " cov");
      }
      continue;
    }
    ASSERT_FALSE(run.departed_parameters.empty()) << what;
    // Every random-walk bias state once, oldest first; only g1 leaves.
    std::vector<double> times;
    for (const ParameterEstimate& e : run.departed_parameters) {
      EXPECT_EQ(e.sensor, "g1") << what;
      times.push_back(e.t);
    }
    for (const ParameterEstimate& e : run.rest) {
      if (e.sensor == "g1") times.push_back(e.t);
    }
    EXPECT_EQ(times, std::vector<double>(g1_times.begin(), g1_times.end()))
        << what;
    // Each as it left: the batch smoother's over the rows up to then.
    for (size_t k = 0; k < run.departed_parameters.size(); k += 2) {
      const ParameterEstimate& e = run.departed_parameters[k];
      const SmootherResult upto = Batch(p, run.departed_at[k]);
      const ParameterEstimate* b = Find(upto.parameters, "g1", e.t);
      ASSERT_NE(b, nullptr) << what << " t=" << e.t;
      const std::string at = what + " g1 t=" + FormatDouble(e.t);
      ExpectNear(e.value, b->value, 1e-8, at + " lagged value");
      ExpectNear(e.cov, b->cov, 1e-8, at + " lagged cov");
    }
    // At the end, every bias state still in the window and the constant:
    // the batch smoother's over the whole log.
    for (const ParameterEstimate& e : run.rest) {
      const ParameterEstimate* b = Find(batch.parameters, e.sensor, e.t);
      ASSERT_NE(b, nullptr) << what << " " << e.sensor << " t=" << e.t;
      const std::string at =
          what + " end " + e.sensor + " t=" + FormatDouble(e.t);
      ExpectNear(e.value, b->value, 1e-8, at + " value");
      ExpectNear(e.cov, b->cov, 1e-8, at + " cov");
    }
    ASSERT_NE(Find(run.rest, "g0", p.setup.prior_t), nullptr) << what;
  }
}

TEST(WindowBiases, NothingReportedUnlessAsked) {
  const Problem p = BiasedProblem(5);
  WindowOptions options;
  options.states = 3;
  SlidingWindow window(p.setup, options);
  size_t reported = 0;
  for (const Measurement& m : p.rows) {
    if (m.t > window.newest_time()) {
      ASSERT_TRUE(window.Process().ok());
      reported += window.filtered_parameters().size() +
                  window.departed_parameters().size();
    }
    ASSERT_TRUE(window.Push(m).ok());
  }
  EXPECT_EQ(reported, 0u);
}

// --- fgs_window
// -------------------------------------------------------------------

// |a - b| <= tol sqrt(b_ii b_jj), entry by entry: covariances compared
// relative to their size (ExpectNear's tolerance is absolute below 1).
void ExpectCovNear(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                   double tol, const std::string& what) {
  ASSERT_EQ(a.rows(), b.rows()) << what;
  ASSERT_EQ(a.cols(), b.cols()) << what;
  for (int i = 0; i < b.rows(); ++i) {
    for (int j = 0; j < b.cols(); ++j) {
      EXPECT_NEAR(a(i, j), b(i, j), tol * std::sqrt(b(i, i) * b(j, j)))
          << what << " (" << i << "," << j << ")";
    }
  }
}

// A bias file as fgs_smooth writes it, read back strictly: the header
// t,sensor,s1..sm,P11..Pmm; each row's values, then empty cells to the width;
// its covariance's upper triangle, then empty cells.
struct BiasFile {
  std::string header;
  std::vector<ParameterEstimate> rows;
};

BiasFile ReadBiases(const std::string& path) {
  BiasFile file;
  LineReader lines(path);
  EXPECT_TRUE(lines.status().ok()) << lines.status().message();
  std::string line;
  if (!lines.Next(&line)) {
    ADD_FAILURE() << path << " is empty";
    return file;
  }
  file.header = line;
  const std::vector<std::string> header = SplitCsvLine(line);
  EXPECT_GE(header.size(), 4u) << path;
  if (header.size() < 4) return file;
  EXPECT_EQ(header[0], "t");
  EXPECT_EQ(header[1], "sensor");
  int m = 0;
  while (2 + m < static_cast<int>(header.size()) &&
         header[2 + m] == "s" + std::to_string(m + 1)) {
    ++m;
  }
  const std::vector<std::string> cov(header.begin() + 2 + m, header.end());
  EXPECT_EQ(cov, CovarianceColumnNames(m)) << path << ": " << line;
  while (lines.Next(&line)) {
    const std::vector<std::string> f = SplitCsvLine(line);
    EXPECT_EQ(f.size(), header.size()) << path << ": " << line;
    if (f.size() != header.size()) continue;
    ParameterEstimate e;
    EXPECT_TRUE(ParseFiniteDouble(f[0], &e.t)) << line;
    e.sensor = f[1];
    int d = 0;
    while (d < m && !f[2 + d].empty()) ++d;
    e.value.resize(d);
    e.cov.resize(d, d);
    for (int i = 0; i < m; ++i) {
      if (i < d) {
        EXPECT_TRUE(ParseFiniteDouble(f[2 + i], &e.value[i])) << line;
      } else {
        EXPECT_TRUE(f[2 + i].empty()) << line;
      }
    }
    size_t c = 2 + m;
    for (int i = 0; i < m; ++i) {
      for (int j = i; j < m; ++j, ++c) {
        if (i < d && j < d) {
          EXPECT_TRUE(ParseFiniteDouble(f[c], &e.cov(i, j))) << line;
          e.cov(j, i) = e.cov(i, j);
        } else {
          EXPECT_TRUE(f[c].empty()) << line;
        }
      }
    }
    file.rows.push_back(std::move(e));
  }
  EXPECT_TRUE(lines.status().ok()) << lines.status().message();
  return file;
}

// cv with nonlinear wheel speed and a scale, two random-walk gnss biases
// (their states leave interleaved in time; the file groups them by sensor,
// as fgs_smooth's) and a constant one, and a calibrated bias (held fixed:
// never reported).
constexpr char kSetup[] =
    "state: cv\n"
    "motion: {q: 0.05}\n"
    "prior: {t: 0, mean: [0, 0, 3, 1], std: [2, 2, 1, 1]}\n"
    "sensors:\n"
    "  walk: {type: gnss_position, R: [[1.0, 0.2], [0.2, 0.6]], rate: 1, "
    "bias: {model: random_walk, q: 0.01, prior_std: [1, 1]}}\n"
    "  offset: {type: gnss_position, std: [0.8, 0.8], rate: 0.5, bias: "
    "{model: constant, prior_std: [2, 2]}}\n"
    "  wheel: {type: speed, std: [0.05], rate: 2, scale: {model: constant, "
    "prior_std: [0.05]}}\n"
    "  fixed: {type: gnss_position, std: [1.2, 1.2], rate: 0.25, bias: {model: "
    "constant, value: [0.3, -0.2]}}\n"
    "  drift: {type: gnss_position, std: [1.0, 1.0], rate: 0.5, bias: "
    "{model: random_walk, q: 0.002, prior_std: [0.5, 0.5]}}\n";

struct Scenario {
  std::string dir;
  Setup setup;
  std::vector<Measurement> rows;
};

Scenario MakeScenario() {
  Scenario s;
  s.dir = testing::MakeTempDir();
  testing::WriteText(s.dir + "/setup.yaml", kSetup);
  EXPECT_TRUE(LoadSetup(s.dir + "/setup.yaml", &s.setup).ok());
  Simulation sim;
  EXPECT_TRUE(Simulate(s.setup, 25.0, 11, &sim).ok());
  s.rows = sim.rows;
  EXPECT_TRUE(WriteLog(s.dir + "/log.csv", s.setup, s.rows).ok());
  return s;
}

testing::RunResult RunWindowProgram(const Scenario& s,
                                    const std::string& args) {
  return testing::RunProgram("fgs_window",
                             "--setup=" + s.dir + "/setup.yaml --log=" + s.dir +
                                 "/log.csv --out=" + s.dir + "/f.csv " + args);
}

TEST(FgsWindowBiases, WholeLogWindowWritesFgsSmoothsBiasesOut) {
  const Scenario s = MakeScenario();
  const auto w = RunWindowProgram(
      s, "--window=100000 --biases_out=" + s.dir +
             "/wb.csv --filtered_biases_out=" + s.dir + "/fb.csv");
  ASSERT_EQ(w.exit_code, 0) << w.err;
  EXPECT_NE(w.out.find("bias and scale estimates (fixed lag) to " + s.dir +
                       "/wb.csv and"),
            std::string::npos)
      << w.out;
  const auto b = testing::RunProgram(
      "fgs_smooth", "--setup=" + s.dir + "/setup.yaml --log=" + s.dir +
                        "/log.csv --out=" + s.dir +
                        "/s.csv --biases_out=" + s.dir + "/sb.csv --quiet");
  ASSERT_EQ(b.exit_code, 0) << b.err;
  const BiasFile window = ReadBiases(s.dir + "/wb.csv");
  const BiasFile smooth = ReadBiases(s.dir + "/sb.csv");
  EXPECT_EQ(window.header, smooth.header);
  EXPECT_EQ(window.header, "t,sensor,s1,s2,P11,P12,P22");
  ASSERT_EQ(window.rows.size(), smooth.rows.size());
  std::set<std::string> sensors;
  for (size_t k = 0; k < smooth.rows.size(); ++k) {
    const ParameterEstimate& a = window.rows[k];
    const ParameterEstimate& e = smooth.rows[k];
    const std::string at = e.sensor + " t=" + FormatDouble(e.t);
    sensors.insert(e.sensor);
    ASSERT_EQ(a.sensor, e.sensor) << "row " << k;
    ASSERT_EQ(a.t, e.t) << at;
    ASSERT_EQ(a.value.size(), e.value.size()) << at;
    // Nonlinear: the window's linearisation tolerance (1e-3 residual sigmas)
    // against the batch solver's convergence.
    for (int i = 0; i < e.value.size(); ++i) {
      EXPECT_NEAR(a.value[i], e.value[i], 0.05 * std::sqrt(e.cov(i, i))) << at;
    }
    ExpectCovNear(a.cov, e.cov, 0.02, at + " cov");
  }
  EXPECT_EQ(sensors,
            (std::set<std::string>{"walk", "offset", "wheel:scale", "drift"}));

  // Filtered: at every time of --out, the constants once informed, the
  // random-walk bias where its sensor has a row; the last constants are the
  // final ones (the same rows).
  StateTable filtered;
  ASSERT_TRUE(ReadStateTable(s.dir + "/f.csv", 4, &filtered).ok());
  const BiasFile fb = ReadBiases(s.dir + "/fb.csv");
  EXPECT_EQ(fb.header, smooth.header);
  std::vector<std::pair<double, std::string>> expected;
  bool offset_seen = false, wheel_seen = false;
  for (double t : filtered.t) {
    bool walk_here = false, drift_here = false;
    for (const Measurement& m : s.rows) {
      if (m.t > t) break;
      offset_seen = offset_seen || m.sensor == 1;
      wheel_seen = wheel_seen || m.sensor == 2;
      walk_here = walk_here || (m.sensor == 0 && m.t == t);
      drift_here = drift_here || (m.sensor == 4 && m.t == t);
    }
    if (walk_here) expected.emplace_back(t, "walk");
    if (offset_seen) expected.emplace_back(t, "offset");
    if (wheel_seen) expected.emplace_back(t, "wheel:scale");
    if (drift_here) expected.emplace_back(t, "drift");
  }
  ASSERT_EQ(fb.rows.size(), expected.size());
  for (size_t k = 0; k < expected.size(); ++k) {
    ASSERT_EQ(fb.rows[k].t, expected[k].first) << "row " << k;
    ASSERT_EQ(fb.rows[k].sensor, expected[k].second) << "row " << k;
  }
  for (const std::string name : {"offset", "wheel:scale"}) {
    const ParameterEstimate* last = nullptr;
    for (const ParameterEstimate& e : fb.rows) {
      if (e.sensor == name) last = &e;
    }
    const ParameterEstimate* end = Find(window.rows, name, s.setup.prior_t);
    ASSERT_NE(last, nullptr);
    ASSERT_NE(end, nullptr);
    for (int i = 0; i < end->value.size(); ++i) {
      EXPECT_NEAR(last->value[i], end->value[i],
                  1e-3 * std::sqrt(end->cov(i, i)))
          << name;
    }
    ExpectCovNear(last->cov, end->cov, 1e-3, name + " cov");
  }
}

TEST(FgsWindowBiases, RandomWalkHasOneRowPerStateTimeAsItLeaves) {
  const Scenario s = MakeScenario();
  const auto r =
      RunWindowProgram(s, "--window=3 --lagged_out=" + s.dir +
                              "/l.csv --biases_out=" + s.dir + "/b.csv");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const BiasFile file = ReadBiases(s.dir + "/b.csv");
  std::set<double> walk_times, drift_times;
  for (const Measurement& m : s.rows) {
    if (m.sensor == 0) walk_times.insert(m.t);
    if (m.sensor == 4) drift_times.insert(m.t);
  }
  ASSERT_GT(walk_times.size(), 10u);
  ASSERT_GT(drift_times.size(), 10u);
  // fgs_smooth's order: walk (every state time, oldest first), offset,
  // wheel:scale, drift (every state time).
  std::vector<std::pair<std::string, double>> expected;
  for (double t : walk_times) expected.emplace_back("walk", t);
  expected.emplace_back("offset", s.setup.prior_t);
  expected.emplace_back("wheel:scale", s.setup.prior_t);
  for (double t : drift_times) expected.emplace_back("drift", t);
  std::vector<std::pair<std::string, double>> got;
  for (const ParameterEstimate& e : file.rows) got.emplace_back(e.sensor, e.t);
  EXPECT_EQ(got, expected);
  // Each covariance is positive definite.
  for (const ParameterEstimate& e : file.rows) {
    EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(e.cov).info(), Eigen::Success)
        << e.sensor << " t=" << e.t;
  }
  // Every state once in --lagged_out, as before.
  StateTable lagged;
  ASSERT_TRUE(ReadStateTable(s.dir + "/l.csv", 4, &lagged).ok());
  EXPECT_TRUE(std::is_sorted(lagged.t.begin(), lagged.t.end()));
  EXPECT_NE(r.out.find(std::to_string(expected.size()) +
                       " bias and scale estimates (fixed lag) to "),
            std::string::npos)
      << r.out;
}

TEST(FgsWindowBiases, RunThatFailsOnABadRowWritesNoBiasFile) {
  const Scenario s = MakeScenario();
  // A bad value far into the log: the run has processed many steps (and
  // gathered their bias rows) when it fails.
  std::string log = testing::ReadText(s.dir + "/log.csv");
  size_t at = 0;
  for (int line = 0; line < 60; ++line) at = log.find('\n', at) + 1;
  const size_t end = log.find('\n', at);
  const std::string row = log.substr(at, end - at);
  const size_t last_comma = row.rfind(',');
  log.replace(at, end - at, row.substr(0, last_comma) + ",nan_value");
  testing::WriteText(s.dir + "/bad.csv", log);
  testing::WriteText(s.dir + "/b.csv", "earlier\n");
  const auto r = testing::RunProgram(
      "fgs_window", "--setup=" + s.dir + "/setup.yaml --log=" + s.dir +
                        "/bad.csv --out=" + s.dir + "/f.csv --window=3 " +
                        "--biases_out=" + s.dir + "/b.csv " +
                        "--filtered_biases_out=" + s.dir + "/fb.csv");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("bad.csv:61:"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(testing::ReadText(s.dir + "/b.csv"), "earlier\n");
  EXPECT_FALSE(testing::FileExists(s.dir + "/fb.csv"));
  EXPECT_FALSE(testing::FileExists(s.dir + "/f.csv"));
  for (const auto& entry : std::filesystem::directory_iterator(s.dir)) {
    EXPECT_EQ(entry.path().filename().string().find(".tmp"), std::string::npos)
        << entry.path();
  }
  // A bias file that is an input or another output is refused up front.
  const auto same =
      RunWindowProgram(s, "--window=3 --biases_out=" + s.dir + "/f.csv");
  EXPECT_NE(same.exit_code, 0);
  EXPECT_NE(same.err.find("--biases_out"), std::string::npos) << same.err;
  const auto input = RunWindowProgram(
      s, "--window=3 --filtered_biases_out=" + s.dir + "/log.csv");
  EXPECT_NE(input.exit_code, 0);
  EXPECT_NE(input.err.find("filtered_biases_out"), std::string::npos)
      << input.err;
}

}  // namespace
}  // namespace fgs
