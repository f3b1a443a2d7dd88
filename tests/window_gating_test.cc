// Chi-square gating in the sliding window (setup key `gate: p`).
//
// - The NIS the window computes equals the innovation NIS of a textbook
//   Kalman filter on the state augmented with the sensors' biases (constant
//   or random walk), for linear cv + gnss problems: this proves that the
//   prediction and its joint covariance (state, biases, the random walk's
//   gap) are the right ones. Rows are pushed the way fgs_window pushes them
//   (each new time tested against the previous time's filtered estimate),
//   and with a Process() after every row (a row at the time of the newest
//   processed state is tested against its filtered estimate).
// - A gate that never fires changes nothing, bit for bit; a gated row leaves
//   no trace (no factor, no state, no bias block); an integrated sensor's
//   next interval starts at a gated row's time, as in the batch smoother.
// - On simulated radar data with 5 % gross errors, the gated window's
//   filtered RMSE stays within 20 % of the clean run's, the gate finds the
//   corrupted rows, and on clean data it rejects about 1 - p of the rows.
// - fgs_window prints the count and the lines of the gated rows.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "Eigen/LU"
#include "factors/angles.h"
#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/metrics.h"
#include "problems/output_file.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "problems/trajectory.h"
#include "solver/batch_smoother.h"
#include "solver/core/gate.h"
#include "solver/sliding_window.h"
#include "tests/augmented_kalman.h"
#include "tests/kalman_rts.h"
#include "tests/test_problems.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::ExpectNear;

// A gate that, on consistent data, fires with probability 1e-12.
constexpr double kNeverFires = 1.0 - 1e-12;

using Problem = testing::LinearProblem;
using testing::Bias;
using testing::MakeLinearProblem;

using testing::AugmentedKalman;

enum class Mode {
  kPerTime,  // Process() when a later time arrives (as fgs_window)
  kPerRow,   // and also after every row
};

struct WindowRun {
  std::vector<WindowGateVerdict> verdicts;  // per row
  std::vector<WindowEstimate> filtered;
  std::vector<WindowEstimate> departed;
  std::vector<WindowEstimate> rest;
  WindowEstimate newest;  // after the last Process()
  WindowCounters counters;
  GatedRows gated;
  int max_states = 0;
};

// Pushes the rows; with skip_first_process the rows of the first time are
// pushed before any Process() (tested against the prior's prediction).
WindowRun RunWindow(const Problem& p, const WindowOptions& options, Mode mode,
                    bool skip_first_process = false) {
  WindowRun run;
  SlidingWindow window(p.setup, options);
  auto process = [&]() {
    const Status s = window.Process();
    ASSERT_TRUE(s.ok()) << s.message();
    for (const auto& e : window.filtered()) run.filtered.push_back(e);
    for (const auto& e : window.departed()) run.departed.push_back(e);
  };
  bool pushed = false;
  for (const Measurement& m : p.rows) {
    if (m.t > window.newest_time() && (pushed || !skip_first_process)) {
      process();
    }
    const Status s = window.Push(m);
    EXPECT_TRUE(s.ok()) << s.message();
    pushed = true;
    run.verdicts.push_back(window.last_gate());
    run.max_states = std::max(run.max_states, window.num_states());
    if (mode == Mode::kPerRow) process();
  }
  process();
  run.newest = window.newest();
  const Status s = window.WindowEstimates(&run.rest);
  EXPECT_TRUE(s.ok()) << s.message();
  run.counters = window.counters();
  run.gated = window.gated();
  return run;
}

WindowRun RunWindow(const Problem& p, int states, Mode mode,
                    bool skip_first_process = false) {
  WindowOptions options;
  options.states = states;
  options.warn_dropped = false;
  return RunWindow(p, options, mode, skip_first_process);
}

Setup WithGate(Setup setup, double p) {
  for (SensorSpec& s : setup.sensors) s.gate = p;
  return setup;
}

// The oracle's NIS of each row for a run in the given mode.
std::vector<double> OracleNis(const Problem& p, Mode mode,
                              AugmentedKalman* kf) {
  std::vector<double> nis(p.rows.size());
  size_t i = 0;
  while (i < p.rows.size()) {
    size_t end = i;
    while (end < p.rows.size() && p.rows[end].t == p.rows[i].t) ++end;
    kf->Predict(p.rows[i].t);
    if (mode == Mode::kPerTime) {
      // Every row of this time against the same prediction.
      for (size_t k = i; k < end; ++k)
        kf->WalkTo(p.rows[k].sensor, p.rows[k].t);
      for (size_t k = i; k < end; ++k) nis[k] = kf->Nis(p.rows[k]);
      for (size_t k = i; k < end; ++k) kf->Update(p.rows[k]);
    } else {
      for (size_t k = i; k < end; ++k) {
        kf->WalkTo(p.rows[k].sensor, p.rows[k].t);
        nis[k] = kf->Nis(p.rows[k]);
        kf->Update(p.rows[k]);
      }
    }
    i = end;
  }
  return nis;
}

// --- The NIS is the Kalman filter's -----------------------------------------

TEST(WindowGating, NisEqualsAugmentedKalmanInnovationNis) {
  const std::vector<std::vector<Bias>> cases = {
      {Bias::kNone},
      {Bias::kNone, Bias::kNone, Bias::kNone},
      {Bias::kConstant, Bias::kNone},
      {Bias::kWalk, Bias::kConstant, Bias::kNone},
      {Bias::kWalk, Bias::kWalk},
  };
  uint64_t seed = 1;
  for (const auto& biases : cases) {
    Problem p = MakeLinearProblem(seed++, biases, 120);
    p.setup = WithGate(p.setup, kNeverFires);
    for (Mode mode : {Mode::kPerTime, Mode::kPerRow}) {
      for (int states : {1, 3, 20}) {
        for (bool skip_first : {false, true}) {
          const std::string what =
              "biases " + std::to_string(biases.size()) + " seed " +
              std::to_string(seed - 1) +
              (mode == Mode::kPerTime ? " per time" : " per row") + " window " +
              std::to_string(states) + (skip_first ? " from the prior" : "");
          const WindowRun run = RunWindow(p, states, mode, skip_first);
          AugmentedKalman kf(p.setup);
          const std::vector<double> nis = OracleNis(p, mode, &kf);
          ASSERT_EQ(run.verdicts.size(), nis.size());
          for (size_t i = 0; i < nis.size(); ++i) {
            ASSERT_TRUE(run.verdicts[i].tested) << what;
            EXPECT_TRUE(run.verdicts[i].passed) << what;
            EXPECT_NEAR(run.verdicts[i].nis, nis[i],
                        1e-8 * std::max(1.0, nis[i]))
                << what << " row " << i << " t=" << p.rows[i].t;
          }
          EXPECT_EQ(run.counters.rows_gated, 0) << what;
          // The oracle is the model the window solves: the last filtered
          // estimates agree.
          ExpectNear(run.newest.x, kf.x(), 1e-8, what + " x");
          ExpectNear(run.newest.P, kf.Px(), 1e-8, what + " P");
        }
      }
    }
  }
}

// A row arriving out of order at the time of a state in the window is tested
// against that state's smoothed estimate (given every processed row): with a
// window holding the whole log, the RTS smoother's over the other rows,
// NIS = e^T (H P H^T + R)^-1 e.
TEST(WindowGating, OutOfOrderRowAtAStateIsTestedAgainstItsSmoothedEstimate) {
  Problem p = MakeLinearProblem(21, {Bias::kNone, Bias::kNone}, 60);
  p.setup = WithGate(p.setup, kNeverFires);
  int tested = 0;
  for (size_t late = 10; late + 1 < p.rows.size(); ++late) {
    // Hold back a row whose time has another row, and push it last.
    if (p.rows[late].t != p.rows[late + 1].t) continue;
    if (p.rows[late].t == p.rows.back().t) continue;
    Problem early = p;
    early.rows.erase(early.rows.begin() + late);
    Problem arrival = early;
    arrival.rows.push_back(p.rows[late]);
    const WindowRun run = RunWindow(arrival, 1000, Mode::kPerTime);
    // The rows processed when it arrives: all but those of the newest time.
    std::vector<Measurement> processed;
    for (const Measurement& r : early.rows) {
      if (r.t < early.rows.back().t) processed.push_back(r);
    }
    KalmanResult rts;
    ASSERT_TRUE(RunKalmanRts(early.setup, processed, &rts).ok());
    const Measurement& m = p.rows[late];
    const size_t k = std::find(rts.t.begin(), rts.t.end(), m.t) - rts.t.begin();
    ASSERT_LT(k, rts.t.size());
    const Eigen::Vector2d e =
        Eigen::Vector2d(m.y[0], m.y[1]) - rts.smoothed_x[k].head<2>();
    const Eigen::Matrix2d S =
        rts.smoothed_P[k].topLeftCorner<2, 2>() + p.setup.sensors[m.sensor].R;
    const double expected = e.dot(S.llt().solve(e));
    ASSERT_TRUE(run.verdicts.back().tested);
    EXPECT_NEAR(run.verdicts.back().nis, expected,
                1e-8 * std::max(1.0, expected))
        << "row " << late;
    ++tested;
  }
  EXPECT_GE(tested, 5);
}

// A row arriving after later states have been solved, between two states,
// is tested against the prediction from the earlier state's smoothed
// estimate: an approximation (it ignores what the later states know about
// the gap). It is loose, not tight: over clean rows the mean NIS is below
// the exact test's 2, and the rate over the 0.99 gate's threshold at most
// about 1 %. Rows released L distinct times late: when L >= 3, L - 2 later
// times have been processed (L <= 2 is the exact, in-order test).
TEST(WindowGating, OutOfOrderRowsBetweenStatesAreTestedLooselyNotTightly) {
  const double threshold = GateThreshold(0.99, 2);
  for (int lateness : {2, 3, 5}) {
    double sum = 0.0;
    int rows = 0, over = 0;
    for (uint64_t seed = 1; seed <= 100; ++seed) {
      Problem p = MakeLinearProblem(seed, {Bias::kNone, Bias::kConstant}, 60);
      p.setup = WithGate(p.setup, kNeverFires);
      // Rows alone at their time (a quarter of them, after the first few)
      // arrive `lateness` distinct times late.
      std::mt19937_64 rng(seed);
      std::vector<Measurement> order;
      std::vector<bool> late;
      std::vector<std::pair<int, Measurement>> pending;  // release time index
      int time_index = 0;
      for (size_t i = 0; i < p.rows.size(); ++i) {
        if (i > 0 && p.rows[i].t != p.rows[i - 1].t) ++time_index;
        for (size_t k = 0; k < pending.size();) {
          if (pending[k].first > time_index) {
            ++k;
            continue;
          }
          order.push_back(pending[k].second);
          late.push_back(true);
          pending.erase(pending.begin() + k);
        }
        const bool alone =
            (i == 0 || p.rows[i - 1].t != p.rows[i].t) &&
            (i + 1 == p.rows.size() || p.rows[i + 1].t != p.rows[i].t);
        if (alone && i > 5 && rng() % 4 == 0) {
          pending.push_back({time_index + lateness, p.rows[i]});
          continue;
        }
        order.push_back(p.rows[i]);
        late.push_back(false);
      }
      Problem arrival = p;
      arrival.rows = order;
      const WindowRun run = RunWindow(arrival, 30, Mode::kPerTime);
      for (size_t i = 0; i < order.size(); ++i) {
        if (!late[i]) continue;
        ASSERT_TRUE(run.verdicts[i].tested);
        sum += run.verdicts[i].nis;
        ++rows;
        if (run.verdicts[i].nis > threshold) ++over;
      }
    }
    const double mean = sum / rows;
    std::printf(
        "%d distinct times late: %d rows, mean NIS %.3f, %.2f %% over "
        "the 0.99 threshold\n",
        lateness, rows, mean, 100.0 * over / rows);
    // The mean of `rows` chi2(2) draws has standard deviation 2/sqrt(rows)
    // (about 0.1 here).
    EXPECT_LE(mean, 2.0 + 3.0 * 2.0 / std::sqrt(rows)) << lateness;
    EXPECT_GE(mean, 1.0) << lateness;
    EXPECT_LE(over, 0.01 * rows + 4.0 * std::sqrt(0.01 * rows) + 1.0)
        << lateness;
  }
}

// --- A gate that does not fire changes nothing; a gated row leaves no trace --

void ExpectIdentical(const std::vector<WindowEstimate>& a,
                     const std::vector<WindowEstimate>& b,
                     const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (size_t k = 0; k < a.size(); ++k) {
    ASSERT_EQ(a[k].t, b[k].t) << what;
    EXPECT_TRUE(a[k].x == b[k].x) << what << " x at t=" << a[k].t;
    EXPECT_TRUE(a[k].P == b[k].P) << what << " P at t=" << a[k].t;
  }
}

TEST(WindowGating, NoGateOrAGateThatNeverFiresChangesNothing) {
  const Problem p =
      MakeLinearProblem(5, {Bias::kWalk, Bias::kConstant, Bias::kNone}, 150);
  Problem gated = p;
  gated.setup = WithGate(p.setup, kNeverFires);
  for (int states : {1, 4, 30}) {
    const WindowRun plain = RunWindow(p, states, Mode::kPerTime);
    const WindowRun with_gate = RunWindow(gated, states, Mode::kPerTime);
    const std::string what = "window " + std::to_string(states);
    for (const WindowGateVerdict& v : plain.verdicts) {
      EXPECT_FALSE(v.tested) << what;
    }
    EXPECT_EQ(plain.counters.rows_gated, 0);
    EXPECT_EQ(with_gate.counters.rows_gated, 0);
    EXPECT_EQ(with_gate.counters.rows_used, 150);
    ExpectIdentical(plain.filtered, with_gate.filtered, what + " filtered");
    ExpectIdentical(plain.departed, with_gate.departed, what + " departed");
    ExpectIdentical(plain.rest, with_gate.rest, what + " rest");
  }
}

TEST(WindowGating, GatedRowAddsNoFactorNoStateAndNoBiasBlock) {
  Problem p = MakeLinearProblem(8, {Bias::kNone, Bias::kConstant}, 80);
  p.setup = WithGate(p.setup, 1.0 - 1e-9);
  // Corrupt the first row of the biased sensor (before it, the sensor has
  // no bias block) and a row alone at its time of the other sensor.
  int first_biased = -1, alone = -1;
  for (size_t i = 20; i < p.rows.size(); ++i) {
    const bool single =
        p.rows[i].t != p.rows[i - 1].t &&
        (i + 1 == p.rows.size() || p.rows[i].t != p.rows[i + 1].t);
    if (alone < 0 && single && p.rows[i].sensor == 0) alone = i;
  }
  for (size_t i = 0; i < p.rows.size(); ++i) {
    if (p.rows[i].sensor == 1) {
      first_biased = i;
      break;
    }
  }
  ASSERT_GE(first_biased, 0);
  ASSERT_GT(alone, 0);
  Problem corrupted = p;
  corrupted.rows[first_biased].y[0] += 300.0;
  corrupted.rows[alone].y[1] -= 300.0;
  Problem without = p;
  without.rows.erase(without.rows.begin() + std::max(first_biased, alone));
  without.rows.erase(without.rows.begin() + std::min(first_biased, alone));
  for (int states : {1, 5, 1000}) {
    const WindowRun run = RunWindow(corrupted, states, Mode::kPerTime);
    const WindowRun reference = RunWindow(without, states, Mode::kPerTime);
    const std::string what = "window " + std::to_string(states);
    EXPECT_EQ(run.counters.rows_gated, 2) << what;
    EXPECT_EQ(run.counters.rows_used, 78) << what;
    EXPECT_FALSE(run.verdicts[first_biased].passed);
    EXPECT_FALSE(run.verdicts[alone].passed);
    EXPECT_GT(run.verdicts[alone].nis, 1e3);
    ASSERT_EQ(run.gated.per_sensor().size(), 2u);
    EXPECT_EQ(run.gated.count(0), 1);
    std::vector<int> lines[2];
    for (const GatedRow& g : run.gated.rows())
      lines[g.sensor].push_back(g.line);
    EXPECT_EQ(lines[0], std::vector<int>{p.rows[alone].line});
    EXPECT_EQ(lines[1], std::vector<int>{p.rows[first_biased].line});
    // The window never saw them: the same states, the same numbers.
    ExpectIdentical(run.filtered, reference.filtered, what + " filtered");
    ExpectIdentical(run.departed, reference.departed, what + " departed");
    ExpectIdentical(run.rest, reference.rest, what + " rest");
  }
}

// An integrated sensor: the row after a gated one measures from the gated
// row's time (not from the row before it), as in the batch smoother, which
// gates the same row; with a window holding the whole log the two agree.
TEST(WindowGating, IntegratedSensorsNextIntervalStartsAtTheGatedRow) {
  Problem p;
  ASSERT_TRUE(
      ParseSetup(
          "state: ct\n"
          "motion: {q_speed: 0.05, q_turn_rate: 0.002}\n"
          "prior: {t: 0, mean: [0, 0, 3, 0.3, 0.02], std: [1, 1, 0.3, 0.1, "
          "0.02]}\n"
          "sensors:\n"
          "  wheel: {type: distance, std: [0.05], scale: {model: constant, "
          "prior_std: [0.05]}, rate: 4, gate: 0.999}\n"
          "  beacon: {type: range, position: [20, 10], std: [0.3], rate: 1}\n",
          "odometry.yaml", &p.setup)
          .ok());
  Simulation sim;
  ASSERT_TRUE(Simulate(p.setup, 10.0, 3, &sim).ok());
  p.rows = sim.rows;
  int corrupted = -1, wheel_rows = 0;
  for (size_t i = 0; i < p.rows.size(); ++i) {
    if (p.rows[i].sensor != 0) continue;
    if (++wheel_rows == 20) corrupted = static_cast<int>(i);
  }
  ASSERT_GT(corrupted, 0);
  p.rows[corrupted].y[0] += 2.0;  // 40 sigma
  WindowOptions o;
  o.states = 100000;
  o.linearization_tolerance = 1e-10;
  // The ct noise held at the estimate converges linearly (sliding_window_
  // test.cc): 1e-10 takes up to ~40 iterations.
  o.max_iterations = 60;
  const WindowRun run = RunWindow(p, o, Mode::kPerTime);
  EXPECT_EQ(run.counters.unconverged_steps, 0);
  EXPECT_FALSE(run.verdicts[corrupted].passed);
  SmootherOptions so;
  so.initial_guess = InitialGuess::kFilter;
  so.scale_log_det = false;  // the window maximises the joint
  SmootherResult batch;
  ASSERT_TRUE(SmoothLog(p.setup, p.rows, "log", so, &batch).ok());
  ASSERT_EQ(batch.gated.total(), 1);
  EXPECT_EQ(batch.gated.rows()[0].row, corrupted);
  EXPECT_EQ(run.counters.rows_gated, 1);
  ASSERT_EQ(run.rest.size(), batch.t.size());
  for (size_t k = 0; k < batch.t.size(); ++k) {
    ASSERT_EQ(run.rest[k].t, batch.t[k]);
    Eigen::VectorXd dx = run.rest[k].x - batch.x[k];
    dx[3] = WrapAngle(dx[3]);
    // To 5e-5: each holds the ct noise at its own converged point (an
    // interval started at the wrong state is off by 1e-1).
    ExpectNear(dx, Eigen::VectorXd::Zero(5), 5e-5,
               "t=" + FormatDouble(batch.t[k]));
    ExpectNear(run.rest[k].P, batch.P[k], 5e-5,
               "P at t=" + FormatDouble(batch.t[k]));
  }
}

// --- Gross errors on simulated data
// --------------------------------------------

constexpr double kOutlierFraction = 0.05;
constexpr double kOutlierSigmas = 20.0;

struct Totals {
  double position_se = 0.0;
  int estimates = 0;
  int rows = 0;
  int gated = 0;
  int gated_corrupted = 0;
  int corrupted = 0;
  double rmse() const { return std::sqrt(position_se / estimates); }
};

void Accumulate(const Simulation& sim, const WindowRun& run,
                const std::set<int>& corrupted, Totals* t) {
  std::map<double, size_t> truth;
  for (size_t k = 0; k < sim.t.size(); ++k) truth[sim.t[k]] = k;
  for (const WindowEstimate& e : run.filtered) {
    const auto it = truth.find(e.t);
    ASSERT_NE(it, truth.end());
    t->position_se +=
        (e.x.head<2>() - sim.x[it->second].head<2>()).squaredNorm();
    ++t->estimates;
  }
  t->rows += static_cast<int>(run.verdicts.size());
  t->corrupted += static_cast<int>(corrupted.size());
  for (size_t i = 0; i < run.verdicts.size(); ++i) {
    if (run.verdicts[i].passed) continue;
    ++t->gated;
    if (corrupted.count(static_cast<int>(i)) > 0) ++t->gated_corrupted;
  }
  EXPECT_EQ(run.counters.rows_gated,
            static_cast<int64_t>(std::count_if(
                run.verdicts.begin(), run.verdicts.end(),
                [](const WindowGateVerdict& v) { return !v.passed; })));
}

TEST(WindowGating, GrossErrorsAreGatedAndTheFilteredRmseStaysWithin20Percent) {
  fgs::Setup base;
  ASSERT_TRUE(
      LoadSetup(testing::SourceDir() + "/data/radar/setup.yaml", &base).ok());
  const fgs::Setup gated_setup = WithGate(base, 0.999);
  Totals clean, clean_gated, plain, gated;
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    Simulation sim;
    ASSERT_TRUE(Simulate(base, 120.0, seed, &sim).ok());
    Problem p{base, sim.rows};
    const std::set<int> none;
    Accumulate(sim, RunWindow(p, 20, Mode::kPerTime), none, &clean);
    Problem g{gated_setup, sim.rows};
    Accumulate(sim, RunWindow(g, 20, Mode::kPerTime), none, &clean_gated);
    const std::set<int> corrupted = testing::CorruptRows(
        base, seed, kOutlierFraction, kOutlierSigmas, &p.rows);
    g.rows = p.rows;
    Accumulate(sim, RunWindow(p, 20, Mode::kPerTime), corrupted, &plain);
    Accumulate(sim, RunWindow(g, 20, Mode::kPerTime), corrupted, &gated);
  }
  std::printf(
      "filtered position RMSE: clean %.4f, corrupted %.4f (%.2fx), "
      "corrupted and gated %.4f (%.2fx); gated %d rows, %d of the %d "
      "corrupted; clean rows gated: %d of %d\n",
      clean.rmse(), plain.rmse(), plain.rmse() / clean.rmse(), gated.rmse(),
      gated.rmse() / clean.rmse(), gated.gated, gated.gated_corrupted,
      gated.corrupted, clean_gated.gated, clean_gated.rows);
  EXPECT_GT(plain.rmse(), 1.2 * clean.rmse()) << "outliers did not hurt";
  EXPECT_LE(gated.rmse(), 1.2 * clean.rmse());
  EXPECT_GE(gated.gated_corrupted, 0.9 * gated.corrupted);
  // At p = 0.999 a clean row is gated with probability 1e-3: on about 3600
  // clean rows, 3.6 expected; 12 is beyond 4 standard deviations.
  const double expected = 1e-3 * clean_gated.rows;
  const double bound = expected + 4.0 * std::sqrt(expected) + 1.0;
  EXPECT_LE(clean_gated.gated, bound);
  EXPECT_LE(gated.gated - gated.gated_corrupted, bound);
}

// --- fgs_window reports the gated rows
// ----------------------------------------

TEST(WindowGating, FgsWindowPrintsTheGatedCountAndLines) {
  const std::string tmp = testing::MakeTempDir();
  testing::WriteText(tmp + "/setup.yaml",
                     "state: cv\nmotion: {q: 0.5}\n"
                     "prior: {t: 0, mean: [0, 0, 5, 2], std: [2, 2, 1, 1]}\n"
                     "sensors:\n"
                     "  gnss: {type: gnss_position, std: [1, 1], gate: 0.999}\n"
                     "  other: {type: gnss_position, std: [1, 1]}\n");
  std::string log = "t,sensor,y1,y2\n";
  for (int k = 1; k <= 20; ++k) {
    const double x = 5.0 * k, y = 2.0 * k;
    // Line k + 1; lines 8 and 15 are 100 m off.
    const double off = (k == 7 || k == 14) ? 100.0 : 0.0;
    log += FormatDouble(k) + ",gnss," + FormatDouble(x + off) + "," +
           FormatDouble(y) + "\n";
  }
  log += "21,other,105,42\n";
  testing::WriteText(tmp + "/log.csv", log);
  const auto r = testing::RunProgram(
      "fgs_window", "--setup=" + tmp + "/setup.yaml --log=" + tmp +
                        "/log.csv --out=" + tmp + "/f.csv --window=3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("processed 21 rows"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0 rows dropped as older than the window, 2 gated"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("gated 2 rows of sensor gnss (lines 8, 15)\n"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("of sensor other"), std::string::npos) << r.out;
  // The gated rows' times have no state: the prior's time and 19 others.
  StateTable filtered;
  ASSERT_TRUE(ReadStateTable(tmp + "/f.csv", 4, &filtered).ok());
  EXPECT_EQ(filtered.t.size(), 20u);
}

}  // namespace
}  // namespace fgs
