// The sliding window against its oracles: the Kalman filter (newest state),
// the RTS smoother over the data up to the window's end (leaving state), the
// batch smoother (a window that holds the whole log), and, on the nonlinear
// example scenarios, the NEES over many simulated runs.

#include "solver/sliding_window.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <sstream>

#include "Eigen/Cholesky"
#include "factors/angles.h"
#include "factors/cv_motion_factor.h"
#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/metrics.h"
#include "problems/output_file.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "problems/trajectory.h"
#include "solver/batch_smoother.h"
#include "tests/kalman_rts.h"
#include "tests/test_problems.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::ExpectNear;

// --- Problems ---------------------------------------------------------------

using Problem = testing::LinearProblem;
using testing::MakeLinearProblem;

Problem LoadScenario(const std::string& name) {
  Problem p;
  const std::string path =
      testing::SourceDir() + "/data/" + name + "/setup.yaml";
  const Status status = LoadSetup(path, &p.setup);
  EXPECT_TRUE(status.ok()) << status.message();
  return p;
}

// --- Running the window ------------------------------------------------------

struct WindowRun {
  std::vector<WindowEstimate> filtered;
  std::vector<WindowEstimate> departed;
  std::vector<double> departed_at;   // the newest time when each left
  std::vector<WindowEstimate> rest;  // the window at the end
  WindowCounters counters;
};

// Rows in arrival order; a later time completes the earlier ones, as in
// fgs_window.
WindowRun RunWindow(const Problem& p, const WindowOptions& options) {
  WindowRun run;
  SlidingWindow window(p.setup, options);
  auto process = [&]() {
    const Status s = window.Process();
    ASSERT_TRUE(s.ok()) << s.message();
    for (const auto& e : window.filtered()) run.filtered.push_back(e);
    for (const auto& e : window.departed()) {
      run.departed.push_back(e);
      run.departed_at.push_back(window.newest_time());
    }
  };
  for (const Measurement& m : p.rows) {
    if (m.t > window.newest_time()) process();
    const Status s = window.Push(m);
    EXPECT_TRUE(s.ok()) << s.message();
  }
  process();
  const Status s = window.WindowEstimates(&run.rest);
  EXPECT_TRUE(s.ok()) << s.message();
  run.counters = window.counters();
  return run;
}

WindowOptions Count(int states) {
  WindowOptions o;
  o.states = states;
  o.warn_dropped = false;
  return o;
}

std::vector<Measurement> Sorted(std::vector<Measurement> rows) {
  std::stable_sort(
      rows.begin(), rows.end(),
      [](const Measurement& a, const Measurement& b) { return a.t < b.t; });
  return rows;
}

// Each filtered estimate equals the Kalman filter's at its time, and every
// Kalman time has one.
void ExpectMatchesKalman(const Problem& p, const WindowRun& run, double tol,
                         const std::string& what) {
  KalmanResult kf;
  const Status s = RunKalmanRts(p.setup, Sorted(p.rows), &kf);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(run.filtered.size(), kf.t.size()) << what;
  for (size_t k = 0; k < kf.t.size(); ++k) {
    ASSERT_EQ(run.filtered[k].t, kf.t[k]) << what;
    const std::string at = what + " t=" + FormatDouble(kf.t[k]);
    ExpectNear(run.filtered[k].x, kf.filtered_x[k], tol, at + " x");
    ExpectNear(run.filtered[k].P, kf.filtered_P[k], tol, at + " P");
  }
}

// --- Linear: Kalman filter, fixed-lag RTS, batch -------------------------

TEST(SlidingWindow, NewestStateEqualsKalmanFilter) {
  for (int states : {1, 2, 10, 50}) {
    for (uint64_t seed = 1; seed <= 4; ++seed) {
      const int sensors = 1 + static_cast<int>(seed % 3);
      const Problem p = MakeLinearProblem(seed, sensors, 150);
      const WindowRun run = RunWindow(p, Count(states));
      ExpectMatchesKalman(
          p, run, 1e-8,
          "window " + std::to_string(states) + " seed " + std::to_string(seed));
      EXPECT_EQ(run.counters.rows_dropped, 0);
      EXPECT_EQ(run.counters.rows_used, 150);
    }
  }
}

TEST(SlidingWindow, LagWindowEqualsKalmanFilter) {
  for (double lag : {0.0, 0.7, 4.0}) {
    const Problem p = MakeLinearProblem(11, 2, 120);
    WindowOptions o;
    o.lag = lag;
    const WindowRun run = RunWindow(p, o);
    ExpectMatchesKalman(p, run, 1e-8, "lag " + FormatDouble(lag));
    // Every state that left was more than `lag` older than the newest.
    for (size_t k = 0; k < run.departed.size(); ++k) {
      EXPECT_LT(run.departed[k].t, run.departed_at[k] - lag);
    }
  }
}

TEST(SlidingWindow, MatchesSharedExpectedFiltered) {
  // The log has a dozen rows out of time order, each at most one distinct
  // time late: a row arriving after a later time is still inside the window
  // (the window holds the newest N states plus the new one until the next
  // time completes it), so even a window of one state absorbs them.
  const std::string dir = testing::TestDataDir() + "/linear_rts";
  Problem p;
  ASSERT_TRUE(LoadSetup(dir + "/setup.yaml", &p.setup).ok());
  LogReader reader(dir + "/log.csv", p.setup);
  Measurement m;
  while (reader.Next(&m)) p.rows.push_back(m);
  ASSERT_TRUE(reader.status().ok()) << reader.status().message();
  ASSERT_FALSE(std::is_sorted(
      p.rows.begin(), p.rows.end(),
      [](const Measurement& a, const Measurement& b) { return a.t < b.t; }));
  StateTable expected;
  ASSERT_TRUE(
      ReadStateTable(dir + "/expected_filtered.csv", 4, &expected).ok());
  for (int states : {1, 2, 10, 50}) {
    WindowOptions o = Count(states);
    o.source = dir + "/log.csv";
    const WindowRun run = RunWindow(p, o);
    ASSERT_EQ(run.filtered.size(), expected.t.size());
    for (size_t k = 0; k < expected.t.size(); ++k) {
      ASSERT_NEAR(run.filtered[k].t, expected.t[k], 1e-12);
      const std::string at = "window " + std::to_string(states) +
                             " t=" + FormatDouble(expected.t[k]);
      ExpectNear(run.filtered[k].x, expected.x[k], 1e-8, at + " x");
      ExpectNear(run.filtered[k].P, expected.P[k], 1e-8, at + " P");
    }
    EXPECT_EQ(run.counters.rows_dropped, 0);
  }
}

TEST(SlidingWindow, LeavingStateEqualsRtsOverDataUpToWindowEnd) {
  for (int states : {1, 3, 10}) {
    const Problem p = MakeLinearProblem(20 + states, 2, 80);
    const WindowRun run = RunWindow(p, Count(states));
    ASSERT_FALSE(run.departed.empty());
    const std::vector<Measurement> sorted = Sorted(p.rows);
    for (size_t k = 0; k < run.departed.size(); ++k) {
      std::vector<Measurement> upto;
      for (const Measurement& m : sorted) {
        if (m.t <= run.departed_at[k]) upto.push_back(m);
      }
      KalmanResult rts;
      ASSERT_TRUE(RunKalmanRts(p.setup, upto, &rts).ok());
      const auto it = std::find(rts.t.begin(), rts.t.end(), run.departed[k].t);
      ASSERT_NE(it, rts.t.end());
      const size_t i = it - rts.t.begin();
      // The window held exactly `states` states after it.
      EXPECT_EQ(static_cast<int>(rts.t.size() - 1 - i), states);
      const std::string at = "window " + std::to_string(states) +
                             " t=" + FormatDouble(run.departed[k].t);
      ExpectNear(run.departed[k].x, rts.smoothed_x[i], 1e-8, at + " x");
      ExpectNear(run.departed[k].P, rts.smoothed_P[i], 1e-8, at + " P");
    }
  }
}

// The final window of a window that holds every state against the batch
// smoother, state by state.
void ExpectFinalWindowIsBatch(const Problem& p, const WindowRun& run,
                              double tol, const std::string& what) {
  SmootherOptions so;
  so.initial_guess = InitialGuess::kFilter;
  so.scale_log_det = false;  // the window maximises the joint
  SmootherResult batch;
  const Status s = SmoothLog(p.setup, Sorted(p.rows), "log", so, &batch);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_TRUE(run.departed.empty()) << what;
  ASSERT_EQ(run.rest.size(), batch.t.size()) << what;
  for (size_t k = 0; k < batch.t.size(); ++k) {
    ASSERT_EQ(run.rest[k].t, batch.t[k]);
    const std::string at = what + " t=" + FormatDouble(batch.t[k]);
    Eigen::VectorXd dx = run.rest[k].x - batch.x[k];
    if (dx.size() == 5) dx[3] = WrapAngle(dx[3]);
    ExpectNear(dx, Eigen::VectorXd::Zero(dx.size()), tol, at + " x");
    ExpectNear(run.rest[k].P, batch.P[k], tol, at + " P");
  }
}

TEST(SlidingWindow, WindowHoldingTheWholeLogIsTheBatchAnswer) {
  for (uint64_t seed : {3, 4}) {
    const Problem p = MakeLinearProblem(seed, 3, 120);
    const WindowRun run = RunWindow(p, Count(10000));
    ExpectFinalWindowIsBatch(p, run, 1e-8,
                             "linear seed " + std::to_string(seed));
  }
}

// Nonlinear, with every kind of block: constant bias (radar), random-walk
// bias (turn), scale and integrated two-state sensors (odometry). The rows
// arrive shuffled locally, so that states, random-walk blocks and
// integrated intervals are inserted between existing ones.
std::vector<Measurement> ShuffleLocally(std::vector<Measurement> rows,
                                        uint64_t seed) {
  std::mt19937_64 rng(seed);
  for (size_t i = 0; i + 3 < rows.size(); i += 3) {
    std::shuffle(rows.begin() + i, rows.begin() + i + 3, rng);
  }
  return rows;
}

Problem OdometryProblem() {
  Problem p;
  const Status s = ParseSetup(
      "state: ct\n"
      "motion: {q_speed: 0.05, q_turn_rate: 0.002}\n"
      "prior: {t: 0, mean: [0, 0, 3, 0.3, 0.02], std: [1, 1, 0.3, 0.1, 0.02]}\n"
      "sensors:\n"
      "  wheel: {type: distance, std: [0.05], scale: {model: constant, "
      "prior_std: [0.05]}, rate: 4}\n"
      "  heading: {type: heading_change, std: [0.005], bias: {model: "
      "random_walk, q: 1.0e-6, prior_std: [0.01]}, rate: 4}\n"
      "  beacon: {type: range, position: [20, 10], std: [0.3], rate: 1}\n"
      "  gnss: {type: gnss_position, std: [3, 3], rate: 0.5, bias: {model: "
      "constant, prior_std: [2, 2]}}\n",
      "odometry.yaml", &p.setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return p;
}

// Radar and gnss with robust losses, and a few gross errors for them to act
// on.
Problem RobustProblem() {
  Problem p;
  const Status s = ParseSetup(
      "state: cv\nmotion: {q: 0.2}\n"
      "prior: {t: 0, mean: [40, -30, -2, 3], std: [5, 5, 2, 2]}\n"
      "sensors:\n"
      "  radar: {type: range_bearing, std: [0.5, 0.01], rate: 2, loss: "
      "{type: huber, scale: 2.0}}\n"
      "  gnss: {type: gnss_position, std: [1.5, 1.5], rate: 1, loss: {type: "
      "cauchy, scale: 3.0}}\n",
      "robust.yaml", &p.setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return p;
}

TEST(SlidingWindow, NonlinearWholeWindowMatchesBatchWithRowsOutOfOrder) {
  std::vector<std::pair<std::string, Problem>> problems = {
      {"radar", LoadScenario("radar")},
      {"turn", LoadScenario("turn")},
      {"odometry", OdometryProblem()},
      {"robust", RobustProblem()}};
  for (auto& [name, p] : problems) {
    Simulation sim;
    ASSERT_TRUE(Simulate(p.setup, 10.0, 7, &sim).ok());
    if (name == "robust") {
      for (size_t i = 3; i < sim.rows.size(); i += 7) sim.rows[i].y[0] += 25.0;
    }
    for (bool shuffle : {false, true}) {
      p.rows = shuffle ? ShuffleLocally(sim.rows, 5) : sim.rows;
      WindowOptions o = Count(100000);
      o.linearization_tolerance = 1e-10;
      o.max_iterations = 20;
      const WindowRun run = RunWindow(p, o);
      EXPECT_EQ(run.counters.rows_dropped, 0) << name;
      EXPECT_EQ(run.counters.rows_used, static_cast<int64_t>(p.rows.size()));
      ExpectFinalWindowIsBatch(p, run, 2e-5,
                               name + (shuffle ? " shuffled" : " in order"));
    }
  }
}

// The batch smoother over the rows up to t: its last state is the filtered
// estimate at t, its states the fixed-lag ones of a window ending at t.
SmootherResult BatchUpTo(const Problem& p, double t) {
  std::vector<Measurement> upto;
  for (const Measurement& m : Sorted(p.rows)) {
    if (m.t <= t) upto.push_back(m);
  }
  SmootherOptions so;
  so.initial_guess = InitialGuess::kFilter;
  so.scale_log_det = false;  // the window maximises the joint
  so.max_iterations = 500;
  SmootherResult batch;
  const Status s = SmoothLog(p.setup, upto, "log", so, &batch);
  EXPECT_TRUE(s.ok()) << s.message();
  return batch;
}

// Linear, with every kind of bias block: a random-walk bias on a sensor that
// reports rarely (its newest bias state outlives the state it sits at), a
// constant bias, and none. Rows arrive in order, so each step's factorisation
// keeps the previous step's work for all but the newest blocks.
TEST(SlidingWindow, LinearWithBiasesEqualsBatchFilteringAndFixedLag) {
  std::mt19937_64 rng(77);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  Problem p;
  ASSERT_TRUE(
      ParseSetup("state: cv\nmotion: {q: 0.3}\n"
                 "prior: {t: 0, mean: [0, 0, 1, 0.5], std: [2, 2, 1, 1]}\n"
                 "sensors:\n"
                 "  walk: {type: gnss_position, R: [[1.0, 0.2], [0.2, 0.6]], "
                 "bias: {model: random_walk, q: 0.05, prior_std: [1, 1]}}\n"
                 "  offset: {type: gnss_position, std: [0.8, 0.8], bias: "
                 "{model: constant, prior_std: [2, 2]}}\n"
                 "  plain: {type: gnss_position, std: [1.5, 1.5]}\n",
                 "biases.yaml", &p.setup)
          .ok());
  double t = 0.0;
  for (int i = 0; i < 90; ++i) {
    if (i == 0 || uniform(rng) > 0.2) t += 0.1 + uniform(rng);
    Measurement m;
    m.t = t;
    const double u = uniform(rng);
    m.sensor = u < 0.15 ? 0 : u < 0.5 ? 1 : 2;
    m.dim = 2;
    m.y[0] = t + 2.0 * uniform(rng);
    m.y[1] = 0.5 * t + 2.0 * uniform(rng);
    m.line = i + 2;
    p.rows.push_back(m);
  }
  for (int states : {1, 3, 10}) {
    const WindowRun run = RunWindow(p, Count(states));
    const std::string what = "window " + std::to_string(states);
    for (size_t k = 0; k < run.filtered.size(); k += 3) {
      const SmootherResult batch = BatchUpTo(p, run.filtered[k].t);
      ASSERT_EQ(batch.t.back(), run.filtered[k].t);
      const std::string at = what + " t=" + FormatDouble(batch.t.back());
      ExpectNear(run.filtered[k].x, batch.x.back(), 1e-8, at + " filtered x");
      ExpectNear(run.filtered[k].P, batch.P.back(), 1e-8, at + " filtered P");
    }
    for (size_t k = 0; k < run.departed.size(); k += 3) {
      const SmootherResult batch = BatchUpTo(p, run.departed_at[k]);
      const auto it =
          std::find(batch.t.begin(), batch.t.end(), run.departed[k].t);
      ASSERT_NE(it, batch.t.end());
      const size_t i = it - batch.t.begin();
      const std::string at = what + " t=" + FormatDouble(batch.t[i]);
      ExpectNear(run.departed[k].x, batch.x[i], 1e-8, at + " lagged x");
      ExpectNear(run.departed[k].P, batch.P[i], 1e-8, at + " lagged P");
    }
  }
}

// Nonlinear, with an integrated sensor that reports so rarely that the
// start state of its interval outlives the window (it stays as an extra
// block until the interval closes), a random-walk bias on it, a scale and a
// constant bias: the window's estimates follow the batch smoother's over the
// same rows to a fraction of their standard deviation. (They differ because
// marginalised factors stay linearised where they were marginalised; in
// this coordinated-turn problem that is up to about 0.2 sigma with 40
// states and grows as the window shrinks: docs/window.md.)
TEST(SlidingWindow, NonlinearWindowWithPendingIntervalsTracksBatchFiltering) {
  Problem p;
  ASSERT_TRUE(
      ParseSetup("state: ct\n"
                 "motion: {q_speed: 0.05, q_turn_rate: 0.002}\n"
                 "prior: {t: 0, mean: [0, 0, 3, 0.3, 0.02], std: [1, 1, "
                 "0.3, 0.1, 0.02]}\n"
                 "sensors:\n"
                 "  wheel: {type: distance, std: [0.05], scale: {model: "
                 "constant, prior_std: [0.05]}, rate: 4}\n"
                 "  heading: {type: heading_change, std: [0.005], bias: "
                 "{model: random_walk, q: 1.0e-6, prior_std: [0.01]}, rate: "
                 "0.05}\n"
                 "  beacon: {type: range, position: [20, 10], std: [0.3], "
                 "rate: 2}\n"
                 "  gnss: {type: gnss_position, std: [3, 3], rate: 1, bias: "
                 "{model: constant, prior_std: [2, 2]}}\n",
                 "pinned.yaml", &p.setup)
          .ok());
  // The heading intervals (20 s, 80 states) are longer than the windows.
  Simulation sim;
  ASSERT_TRUE(Simulate(p.setup, 45.0, 9, &sim).ok());
  p.rows = sim.rows;
  std::vector<WindowOptions> windows = {Count(40)};
  windows.emplace_back();
  windows.back().lag = 10.0;
  for (WindowOptions& o : windows) {
    o.linearization_tolerance = 1e-9;
    // The ct noise is held at the estimate and moves with it, a fixed-point
    // iteration that converges linearly: to 1e-9 it takes up to ~40 steps.
    o.max_iterations = 60;
    const WindowRun run = RunWindow(p, o);
    EXPECT_EQ(run.counters.rows_dropped, 0);
    EXPECT_EQ(run.counters.unconverged_steps, 0);
    double worst = 0.0;
    auto distance = [&](const WindowEstimate& e, const SmootherResult& batch) {
      const size_t i =
          std::find(batch.t.begin(), batch.t.end(), e.t) - batch.t.begin();
      EXPECT_LT(i, batch.t.size());
      if (i >= batch.t.size()) return;
      Eigen::VectorXd d = e.x - batch.x[i];
      d[3] = WrapAngle(d[3]);
      const double dist = std::sqrt(d.dot(batch.P[i].ldlt().solve(d)));
      worst = std::max(worst, dist);
      // Standard deviations within 10 %.
      for (int c = 0; c < 5; ++c) {
        EXPECT_NEAR(std::sqrt(e.P(c, c) / batch.P[i](c, c)), 1.0, 0.1)
            << "t=" << e.t;
      }
    };
    for (size_t k = 0; k < run.filtered.size(); k += 12) {
      distance(run.filtered[k], BatchUpTo(p, run.filtered[k].t));
    }
    for (size_t k = 0; k < run.departed.size(); k += 12) {
      distance(run.departed[k], BatchUpTo(p, run.departed_at[k]));
    }
    EXPECT_LT(worst, 0.25) << "window " << o.states << " lag " << o.lag;
    std::cout << "window " << o.states << " lag " << o.lag
              << ": largest Mahalanobis distance to the batch " << worst
              << "\n";
  }
}

TEST(SlidingWindow, OutOfOrderRowsInsideTheWindowKeepTheFilterExact) {
  // Swap single rows with the next time's, as a receiver that reports late
  // would: the late row still arrives before the time after it.
  Problem p = MakeLinearProblem(31, 2, 400);
  std::vector<Measurement>& r = p.rows;
  int swapped = 0;
  for (size_t i = 1; i + 2 < r.size(); i += 5) {
    if (r[i - 1].t < r[i].t && r[i].t < r[i + 1].t && r[i + 1].t < r[i + 2].t) {
      std::swap(r[i], r[i + 1]);
      ++swapped;
    }
  }
  ASSERT_GT(swapped, 10);
  for (int states : {1, 4}) {
    const WindowRun run = RunWindow(p, Count(states));
    ExpectMatchesKalman(p, run, 1e-8, "window " + std::to_string(states));
    EXPECT_EQ(run.counters.rows_dropped, 0);
  }
}

TEST(SlidingWindow, RowsOlderThanTheWindowAreDroppedAndCounted) {
  const Problem p = MakeLinearProblem(41, 1, 60);
  const WindowRun reference = RunWindow(p, Count(3));
  // The same rows, with copies of early rows (moved a little in time so as
  // not to be duplicates) arriving long after the window has moved on.
  Problem late = p;
  for (int i = 0; i < 5; ++i) {
    Measurement m = p.rows[2 * i];
    m.t += 1e-3;
    late.rows.insert(late.rows.begin() + 40 + i, m);
  }
  const WindowRun run = RunWindow(late, Count(3));
  EXPECT_EQ(run.counters.rows_dropped, 5);
  EXPECT_EQ(run.counters.rows_used, 60);
  ASSERT_EQ(run.filtered.size(), reference.filtered.size());
  for (size_t k = 0; k < run.filtered.size(); ++k) {
    EXPECT_EQ(run.filtered[k].x, reference.filtered[k].x);
    EXPECT_EQ(run.filtered[k].P, reference.filtered[k].P);
  }
}

TEST(SlidingWindow, InputFaultsNameTheLine) {
  const Problem p = MakeLinearProblem(51, 1, 10);
  WindowOptions o = Count(5);
  o.source = "in.csv";
  SlidingWindow window(p.setup, o);
  ASSERT_TRUE(window.Push(p.rows[0]).ok());
  Status s = window.Push(p.rows[0]);
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.message(),
            "in.csv:2: duplicate of line 2 (same time, sensor and values)");
  Measurement early = p.rows[1];
  early.t = p.setup.prior_t - 1.0;
  early.line = 9;
  s = window.Push(early);
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind("in.csv:9: time", 0), 0u) << s.message();
  // A row within the time resolution of a state shares it (and is
  // predicted to its own time): no state 1e-10 s away.
  const int states_before = window.num_states();
  Measurement close = p.rows[0];
  close.t += 1e-10;
  close.line = 11;
  close.y[0] += 0.5;
  EXPECT_TRUE(window.Push(close).ok());
  EXPECT_EQ(window.num_states(), states_before);
  EXPECT_FALSE(ValidateWindowOptions(WindowOptions()).ok());
  WindowOptions both = Count(3);
  both.lag = 1.0;
  EXPECT_FALSE(ValidateWindowOptions(both).ok());
  SlidingWindow invalid(p.setup, both);
  EXPECT_FALSE(invalid.Push(p.rows[0]).ok());
  EXPECT_FALSE(invalid.Process().ok());
}

void ExpectCeresAgreesWithSquareRoot(const std::string& scenario, int window,
                                     double tol) {
  Problem p = LoadScenario(scenario);
  Simulation sim;
  ASSERT_TRUE(Simulate(p.setup, 20.0, 3, &sim).ok());
  p.rows = sim.rows;
  WindowOptions a = Count(window);
  a.linearization_tolerance = 1e-9;
  a.max_iterations = 30;
  WindowOptions b = a;
  b.solver = WindowOptions::Solver::kCeres;
  const WindowRun ra = RunWindow(p, a), rb = RunWindow(p, b);
  ASSERT_EQ(ra.filtered.size(), rb.filtered.size());
  for (size_t k = 0; k < ra.filtered.size(); ++k) {
    ExpectNear(ra.filtered[k].x, rb.filtered[k].x, tol, "x");
    ExpectNear(ra.filtered[k].P, rb.filtered[k].P, tol, "P");
  }
}

TEST(SlidingWindow, CeresSolverAgreesWithSquareRoot) {
  ExpectCeresAgreesWithSquareRoot("radar", 8, 1e-6);
}

// With the ct motion factor's state-dependent noise (held at each
// iterate, its cached residuals rewhitened as the reference moves). Ceres
// solves each step with the noise held where the step starts, the
// square-root path to the point that holds it at itself: they differ by
// that, well inside the tolerance.
TEST(SlidingWindow, CeresSolverAgreesWithSquareRootOnTurns) {
  ExpectCeresAgreesWithSquareRoot("turn", 10, 1e-5);
}

// --- Nonlinear: NEES over simulated runs -------------------------------------

// The average NEES over M runs of one well-separated state per run (errors of
// different runs are independent) lies in [chi2_0.025(M n), chi2_0.975(M n)] /
// M.
void ExpectConsistent(const std::string& scenario, int window, double duration,
                      int runs) {
  Problem p = LoadScenario(scenario);
  const int n = p.setup.state_dim();
  double filtered_sum = 0.0, lagged_sum = 0.0;
  for (int seed = 1; seed <= runs; ++seed) {
    Simulation sim;
    ASSERT_TRUE(Simulate(p.setup, duration, 1000 + seed, &sim).ok());
    p.rows = sim.rows;
    const WindowRun run = RunWindow(p, Count(window));
    std::vector<int> all(n);
    for (int i = 0; i < n; ++i) all[i] = i;
    auto nees = [&](const WindowEstimate& e) {
      const auto it = std::find(sim.t.begin(), sim.t.end(), e.t);
      EXPECT_NE(it, sim.t.end());
      Eigen::VectorXd err = e.x - sim.x[it - sim.t.begin()];
      for (int i = 0; i < n; ++i) {
        if (p.setup.motion->IsAngle(i)) err[i] = WrapAngle(err[i]);
      }
      return Nees(err, e.P, all);
    };
    // Filtered: the last state. Lagged: the state that left the window
    // nearest the middle of the run.
    filtered_sum += nees(run.filtered.back());
    size_t mid = 0;
    for (size_t k = 0; k < run.departed.size(); ++k) {
      if (std::abs(run.departed[k].t - duration / 2) <
          std::abs(run.departed[mid].t - duration / 2)) {
        mid = k;
      }
    }
    ASSERT_FALSE(run.departed.empty());
    lagged_sum += nees(run.departed[mid]);
  }
  const double low = ChiSquareQuantile(0.025, runs * n) / runs;
  const double high = ChiSquareQuantile(0.975, runs * n) / runs;
  const double filtered = filtered_sum / runs, lagged = lagged_sum / runs;
  EXPECT_GT(filtered, low) << scenario << " filtered";
  EXPECT_LT(filtered, high) << scenario << " filtered";
  EXPECT_GT(lagged, low) << scenario << " lagged";
  EXPECT_LT(lagged, high) << scenario << " lagged";
  std::cout << scenario << ": average NEES over " << runs << " runs: filtered "
            << filtered << ", lagged " << lagged << ", 95 % interval [" << low
            << ", " << high << "]\n";
}

TEST(SlidingWindowConsistency, RadarNeesInsideInterval) {
  ExpectConsistent("radar", 10, 40.0, 60);
}
TEST(SlidingWindowConsistency, TurnNeesInsideInterval) {
  ExpectConsistent("turn", 20, 30.0, 60);
}
TEST(SlidingWindowConsistency, BeaconsNeesInsideInterval) {
  ExpectConsistent("beacons", 5, 40.0, 60);
}

// --- fgs_window
// ------------------------------------------------------------------

TEST(FgsWindow, ReproducesExpectedFilteredAndWritesEveryStateOnce) {
  const std::string dir = testing::TestDataDir() + "/linear_rts";
  const std::string tmp = testing::MakeTempDir();
  const auto r = testing::RunProgram(
      "fgs_window", "--setup=" + dir + "/setup.yaml --log=" + dir +
                        "/log.csv --out=" + tmp + "/f.csv --lagged_out=" + tmp +
                        "/l.csv --window=3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("per-step latency: median"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0 rows dropped"), std::string::npos) << r.out;
  StateTable expected, filtered, lagged, smoothed;
  ASSERT_TRUE(
      ReadStateTable(dir + "/expected_filtered.csv", 4, &expected).ok());
  ASSERT_TRUE(
      ReadStateTable(dir + "/expected_smoothed.csv", 4, &smoothed).ok());
  ASSERT_TRUE(ReadStateTable(tmp + "/f.csv", 4, &filtered).ok());
  ASSERT_TRUE(ReadStateTable(tmp + "/l.csv", 4, &lagged).ok());
  ASSERT_EQ(filtered.t.size(), expected.t.size());
  for (size_t k = 0; k < expected.t.size(); ++k) {
    ExpectNear(filtered.x[k], expected.x[k], 1e-8, "x");
    ExpectNear(filtered.P[k], expected.P[k], 1e-8, "P");
  }
  // Every state once, in time order; the last ones (the final window) are
  // the smoother's.
  ASSERT_EQ(lagged.t, smoothed.t);
  ExpectNear(lagged.x.back(), smoothed.x.back(), 1e-8, "last x");
  ExpectNear(lagged.P.back(), smoothed.P.back(), 1e-8, "last P");
  EXPECT_FALSE(testing::FileExists(tmp + "/f.csv.tmp"));
}

TEST(FgsWindow, BadInputFailsOnOneLineAndWritesNothing) {
  const std::string tmp = testing::MakeTempDir();
  const std::string setup = testing::SourceDir() + "/data/gnss/setup.yaml";
  testing::WriteText(tmp + "/log.csv",
                     "t,sensor,y1,y2\n1,gnss,1,2\n2,gnss,1,x\n");
  struct Case {
    std::string args, message;
  };
  const std::vector<Case> cases = {
      {"--log=" + tmp + "/log.csv --window=3", "log.csv:3: value y2 'x'"},
      {"--log=" + tmp + "/log.csv", "exactly one of --window"},
      {"--log=" + tmp + "/log.csv --window=3 --lag=2",
       "exactly one of --window"},
      {"--log=" + tmp + "/log.csv --window=0", "--window must be at least 1"},
      {"--log=" + tmp + "/log.csv --lag=-1", "--lag must be"},
      {"--log=" + tmp + "/missing.csv --window=2", "missing.csv"},
  };
  for (const Case& c : cases) {
    const auto r =
        testing::RunProgram("fgs_window", "--setup=" + setup + " --out=" + tmp +
                                              "/out.csv " + c.args);
    EXPECT_NE(r.exit_code, 0) << c.args;
    EXPECT_NE(r.err.find(c.message), std::string::npos)
        << c.args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(testing::FileExists(tmp + "/out.csv")) << c.args;
  }
}

}  // namespace
}  // namespace fgs
