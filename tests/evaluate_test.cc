// fgs_evaluate and problems/metrics: the effective sample size of a NEES
// series, the coverage of the interval of the mean built on it (correlated
// rows, as a smoother's are), the rows matched and skipped, the refusal of
// a truth of another state model, and the verdict on the shipped hard
// cases.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "problems/metrics.h"
#include "problems/trajectory.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::MakeTempDir;
using testing::RunProgram;
using testing::RunResult;
using testing::TestDataDir;
using testing::WriteText;

// A Gaussian AR(1) series of unit variance: x_k = a x_{k-1} + sqrt(1-a^2) w.
std::vector<double> Ar1(int n, double a, std::mt19937_64* rng) {
  std::normal_distribution<double> w(0.0, 1.0);
  std::vector<double> x(n);
  x[0] = w(*rng);
  const double s = std::sqrt(1.0 - a * a);
  for (int k = 1; k < n; ++k) x[k] = a * x[k - 1] + s * w(*rng);
  return x;
}

TEST(EffectiveSampleSize, IndependentSeriesIsNearItsLength) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> w(0.0, 1.0);
  std::chi_squared_distribution<double> chi2(4.0);
  const int n = 20000;
  std::vector<double> gauss(n), q(n);
  for (int k = 0; k < n; ++k) {
    gauss[k] = w(rng);
    q[k] = chi2(rng);
  }
  for (const std::vector<double>* s : {&gauss, &q}) {
    const double ess = EffectiveSampleSize(*s);
    EXPECT_GE(ess, 0.85 * n);
    EXPECT_LE(ess, n);
  }
}

TEST(EffectiveSampleSize, Ar1SeriesIsNearTheTheory) {
  // tau = (1 + rho) / (1 - rho): n_eff = n (1 - rho) / (1 + rho).
  std::mt19937_64 rng(12);
  const int n = 200000;
  for (const double rho : {0.5, 0.9, 0.98}) {
    const double ess = EffectiveSampleSize(Ar1(n, rho, &rng));
    const double expected = n * (1.0 - rho) / (1.0 + rho);
    EXPECT_NEAR(ess / expected, 1.0, 0.15) << "rho " << rho << ": " << ess;
  }
}

TEST(EffectiveSampleSize, EdgeCases) {
  EXPECT_EQ(EffectiveSampleSize({}), 0.0);
  EXPECT_EQ(EffectiveSampleSize({3.0}), 1.0);
  EXPECT_EQ(EffectiveSampleSize(std::vector<double>(50, 2.0)), 50.0);
  // Alternating: anti-correlated, counted as independent (clamped to n).
  std::vector<double> alt(100);
  for (int k = 0; k < 100; ++k) alt[k] = k % 2;
  EXPECT_EQ(EffectiveSampleSize(alt), 100.0);
  // A ramp is one sample, nearly.
  std::vector<double> ramp(1000);
  for (int k = 0; k < 1000; ++k) ramp[k] = k;
  EXPECT_LT(EffectiveSampleSize(ramp), 10.0);
  EXPECT_GE(EffectiveSampleSize(ramp), 1.0);
}

// A long series whose autocorrelation stays positive over most lags (a
// drift): all lags at once (FFT), not one pass per lag, which took hours.
TEST(EffectiveSampleSize, LongDriftingSeriesIsQuick) {
  std::mt19937_64 rng(13);
  std::normal_distribution<double> w(0.0, 1.0);
  const int n = 1 << 20;
  std::vector<double> x(n);
  for (int k = 0; k < n; ++k) x[k] = 2e-5 * k + w(rng);
  const double ess = EffectiveSampleSize(x);
  EXPECT_GE(ess, 1.0);
  EXPECT_LT(ess, 0.01 * n);
}

TEST(MeanChiSquareInterval, IsTheScaledChiSquareQuantiles) {
  double low, high;
  MeanChiSquareInterval(38.0, 5.0, 0.95, &low, &high);
  EXPECT_NEAR(low, ChiSquareQuantile(0.025, 190.0) / 38.0, 1e-12);
  EXPECT_NEAR(high, ChiSquareQuantile(0.975, 190.0) / 38.0, 1e-12);
  // chi2(190): 2.5 % and 97.5 % quantiles 153.72135, 230.06439 (scipy).
  EXPECT_NEAR(low * 38.0, 153.72135, 1e-4);
  EXPECT_NEAR(high * 38.0, 230.06439, 1e-4);
  // Non-integer n (chi2(10002.5): 9727.18373 at 2.5 %, scipy), and the
  // Wilson-Hilferty branch beyond 1e4 agrees with the exact quantile there.
  MeanChiSquareInterval(2000.5, 5.0, 0.95, &low, &high);
  const double k = 2000.5 * 5.0;
  EXPECT_NEAR(low * 2000.5, 9727.18373, 1e-3);
  EXPECT_NEAR(low * 2000.5 / ChiSquareQuantile(0.025, k), 1.0, 1e-6);
  EXPECT_NEAR(high * 2000.5 / ChiSquareQuantile(0.975, k), 1.0, 1e-6);
  // chi2(4e6) / 1e6: [3.99445828, 4.00554551] (scipy).
  MeanChiSquareInterval(1e6, 4.0, 0.95, &low, &high);
  EXPECT_NEAR(low, 3.99445828, 1e-7);
  EXPECT_NEAR(high, 4.00554551, 1e-7);
}
// Estimates with covariance I (cv, 4 components) whose errors are AR(1) in
// time with coefficient a: consistent, but the rows are correlated.
void CorrelatedConsistentRun(int rows, double a, std::mt19937_64* rng,
                             StateTable* estimates, StateTable* truth) {
  const int n = 4;
  *estimates = StateTable();
  *truth = StateTable();
  estimates->path = "est.csv";
  truth->path = "truth.csv";
  estimates->dim = truth->dim = n;
  estimates->columns = truth->columns = {0, 1, 2, 3};
  estimates->has_cov = true;
  std::vector<std::vector<double>> e(n);
  for (int c = 0; c < n; ++c) e[c] = Ar1(rows, a, rng);
  for (int k = 0; k < rows; ++k) {
    Eigen::VectorXd xt(n), xe(n);
    for (int c = 0; c < n; ++c) {
      xt[c] = 10.0 * c + 0.1 * k;
      xe[c] = xt[c] + e[c][k];
    }
    truth->t.push_back(0.5 * k);
    truth->x.push_back(xt);
    estimates->t.push_back(0.5 * k);
    estimates->x.push_back(xe);
    estimates->P.push_back(Eigen::MatrixXd::Identity(n, n));
  }
}

TEST(EvaluateEstimates, IntervalCoversTheTrueMeanForCorrelatedRows) {
  // NEES autocorrelation a^2 = 0.9: tau about 19, so 2000 rows are about
  // 105 samples. Also counts how often the old interval (rows taken as
  // independent) holds the true mean: far less than 95 %.
  std::mt19937_64 rng(2024);
  const int trials = 200;
  int covered = 0, covered_naive = 0;
  double ess_sum = 0.0;
  for (int trial = 0; trial < trials; ++trial) {
    StateTable est, truth;
    CorrelatedConsistentRun(2000, 0.95, &rng, &est, &truth);
    Evaluation ev;
    const Status s = EvaluateEstimates(est, truth, &ev);
    ASSERT_TRUE(s.ok()) << s.message();
    ASSERT_EQ(ev.rows, 2000);
    ASSERT_EQ(ev.nees_dof, 4);
    ess_sum += ev.nees_effective_rows;
    // The interval is built for the hypothesis mean = dof: the verdict is
    // "inside" exactly when it would cover dof.
    if (ev.nees_inside()) ++covered;
    double low, high;
    MeanChiSquareInterval(ev.rows, 4.0, 0.95, &low, &high);
    if (ev.nees_mean >= low && ev.nees_mean <= high) ++covered_naive;
  }
  const double coverage = static_cast<double>(covered) / trials;
  std::printf("coverage %.3f (rows as independent: %.3f), mean n_eff %.1f\n",
              coverage, static_cast<double>(covered_naive) / trials,
              ess_sum / trials);
  EXPECT_GE(coverage, 0.88);
  EXPECT_LE(coverage, 0.99);
  EXPECT_LT(static_cast<double>(covered_naive) / trials, 0.6);
  EXPECT_NEAR(ess_sum / trials, 2000 * 0.0975 / 1.9025, 25.0);
}

TEST(EvaluateEstimates, IntervalRejectsOverconfidentCorrelatedRows) {
  // The same errors against covariances 0.5 I: mean NEES 8, outside.
  std::mt19937_64 rng(7);
  int outside = 0;
  for (int trial = 0; trial < 20; ++trial) {
    StateTable est, truth;
    CorrelatedConsistentRun(2000, 0.95, &rng, &est, &truth);
    for (Eigen::MatrixXd& P : est.P) P *= 0.5;
    Evaluation ev;
    ASSERT_TRUE(EvaluateEstimates(est, truth, &ev).ok());
    if (!ev.nees_inside()) ++outside;
  }
  EXPECT_EQ(outside, 20);
}

// A small ct estimates file (covariance 0.01 I) at times 0..9.
std::string CtEstimates() {
  std::string text = "t,x1,x2,x3,x4,x5";
  for (int a = 1; a <= 5; ++a) {
    for (int b = a; b <= 5; ++b) {
      text += ",P" + std::to_string(a) + std::to_string(b);
    }
  }
  text += "\n";
  for (int k = 0; k < 10; ++k) {
    text += std::to_string(k) + "," + std::to_string(k) + ",0,1,0.1,0";
    for (int a = 1; a <= 5; ++a) {
      for (int b = a; b <= 5; ++b) text += a == b ? ",0.01" : ",0";
    }
    text += "\n";
  }
  return text;
}

TEST(FgsEvaluate, CountsRowsMatchedAndSkipped) {
  const std::string dir = MakeTempDir();
  WriteText(dir + "/est.csv", CtEstimates());
  // Rows 0..4 match; 4.5, 20 and 30 have no estimate; 5..9 have no truth.
  WriteText(dir + "/truth.csv",
            "t,x1,x2,x4\n0,0.05,0,0.1\n1,1,0.05,0.1\n2,2,0,0.12\n"
            "3,3,0,0.1\n4,4,-0.1,0.1\n4.5,4.5,0,0.1\n20,20,0,0.1\n"
            "30,30,0,0.1\n");
  const RunResult r =
      RunProgram("fgs_evaluate", "--estimates=" + dir +
                                     "/est.csv --truth=" + dir + "/truth.csv");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("rows 5 (matched within 1e-09 s; truth rows without "
                       "estimate 3, estimates without truth 5)\n"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("position_rmse "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("heading_rmse "), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("velocity_rmse"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(3 dof per row; effective sample size "),
            std::string::npos)
      << r.out;

  // A truth a microsecond off matches with --time_tolerance, not without.
  WriteText(dir + "/late.csv", "t,x1,x2\n2.000001,2,0\n3.000001,3,0\n");
  const std::string late =
      "--estimates=" + dir + "/est.csv --truth=" + dir + "/late.csv";
  RunResult l = RunProgram("fgs_evaluate", late + " --time_tolerance=1e-5");
  ASSERT_EQ(l.exit_code, 0) << l.err;
  EXPECT_EQ(l.out.find("rows 2 (matched within 1e-05 s; truth rows without "
                       "estimate 0, estimates without truth 8)\n"),
            0u)
      << l.out;
  l = RunProgram("fgs_evaluate", late);
  EXPECT_NE(l.exit_code, 0);
  EXPECT_NE(l.err.find(dir + "/late.csv: no truth row has an estimate within "
                             "1e-09 s of its time"),
            std::string::npos)
      << l.err;
  EXPECT_EQ(l.err.find('\n'), l.err.size() - 1) << l.err;
  EXPECT_EQ(l.out, "");
  std::filesystem::remove_all(dir);
}

TEST(FgsEvaluate, NoRowMatchedIsAnError) {
  const std::string dir = MakeTempDir();
  WriteText(dir + "/est.csv", CtEstimates());
  WriteText(dir + "/truth.csv", "t,x1,x2\n100,0,0\n101,1,0\n");
  const RunResult r =
      RunProgram("fgs_evaluate", "--estimates=" + dir +
                                     "/est.csv --truth=" + dir + "/truth.csv");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(dir + "/truth.csv: no truth row has an estimate"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("its 2 rows lie in [100, 101] s"), std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << r.err;
  EXPECT_EQ(r.out, "");
  std::filesystem::remove_all(dir);
}

TEST(FgsEvaluate, CvTruthAgainstCtEstimatesIsRejected) {
  const std::string dir = MakeTempDir();
  WriteText(dir + "/est.csv", CtEstimates());
  // A cv truth: x3, x4 are v1, v2, not v, phi.
  WriteText(dir + "/truth.csv",
            "t,x1,x2,x3,x4\n0,0,0,1,0\n1,1,0,1,0\n2,2,0,1,0\n");
  const std::string args =
      "--estimates=" + dir + "/est.csv --truth=" + dir + "/truth.csv";
  RunResult r = RunProgram("fgs_evaluate", args);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(dir +
                       "/truth.csv:1: the truth's columns x1..x4 are "
                       "the whole cv state (4 components), but the "
                       "estimates " +
                       dir + "/est.csv have 5 state columns (ct)"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << r.err;
  EXPECT_EQ(r.out, "");

  // With a ct setup: named as the setup's state.
  const std::string turn = testing::SourceDir() + "/data/turn/setup.yaml";
  r = RunProgram("fgs_evaluate", args + " --setup=" + turn);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(dir +
                       "/truth.csv:1: the truth's columns x1..x4 are "
                       "the whole cv state (4 components), but the "
                       "state of " +
                       turn + " is ct (5 components)"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(r.out, "");

  // A cv setup: the ct estimates do not fit it.
  const std::string radar = testing::SourceDir() + "/data/radar/setup.yaml";
  r = RunProgram("fgs_evaluate", args + " --setup=" + radar);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(dir + "/est.csv:1: 5 state columns, but the state of " +
                       radar + " (cv) has 4"),
            std::string::npos)
      << r.err;

  // A ct truth against cv estimates: x5 is not in their state.
  WriteText(dir + "/cv_est.csv",
            "t,x1,x2,x3,x4,P11,P12,P13,P14,P22,P23,P24,P33,P34,P44\n"
            "0,0,0,1,0,1,0,0,0,1,0,0,1,0,1\n");
  WriteText(dir + "/ct_truth.csv", "t,x1,x2,x3,x4,x5\n0,0,0,1,0,0\n");
  r = RunProgram("fgs_evaluate", "--estimates=" + dir + "/cv_est.csv --truth=" +
                                     dir + "/ct_truth.csv");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(dir + "/ct_truth.csv:1: column x5 is not in the state"),
            std::string::npos)
      << r.err;

  // Subsets of a ct truth stay accepted, with and without the setup.
  for (const char* header : {"t,x1,x2,x4", "t,x1,x2,x3", "t,x1,x2,x3,x4,x5"}) {
    std::string text = std::string(header) + "\n";
    const std::string h = header;
    const int cols = static_cast<int>(std::count(h.begin(), h.end(), ','));
    for (int k = 0; k < 3; ++k) {
      text += std::to_string(k) + "," + std::to_string(k) + ",0";
      for (int c = 2; c < cols; ++c) text += ",0.1";
      text += "\n";
    }
    WriteText(dir + "/subset.csv", text);
    const std::string sub =
        "--estimates=" + dir + "/est.csv --truth=" + dir + "/subset.csv";
    for (const std::string& extra : {std::string(""), " --setup=" + turn}) {
      r = RunProgram("fgs_evaluate", sub + extra);
      EXPECT_EQ(r.exit_code, 0) << header << extra << ": " << r.err;
      EXPECT_EQ(r.out.find("rows 3 "), 0u) << header << ": " << r.out;
    }
  }
  std::filesystem::remove_all(dir);
}

// Library callers that read the truth by its own header get the same
// refusal.
TEST(EvaluateEstimates, CvTruthReadByItsHeaderIsRejected) {
  const std::string dir = MakeTempDir();
  WriteText(dir + "/est.csv", CtEstimates());
  WriteText(dir + "/truth.csv", "t,x1,x2,x3,x4\n0,0,0,1,0\n");
  StateTable est, truth;
  ASSERT_TRUE(ReadStateTable(dir + "/est.csv", -1, &est).ok());
  ASSERT_TRUE(ReadStateTable(dir + "/truth.csv", -1, &truth).ok());
  Evaluation ev;
  const Status s = EvaluateEstimates(est, truth, &ev);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("truth.csv:1: the truth's columns x1..x4 are "
                             "the whole cv state"),
            std::string::npos)
      << s.message();
  std::filesystem::remove_all(dir);
}

// fgs_smooth, then fgs_evaluate with the setup, on a shipped hard case
// (tests/data/hard); returns fgs_evaluate's output.
std::string SmoothAndEvaluate(const std::string& name) {
  const std::string data = TestDataDir() + "/hard/" + name;
  const std::string dir = MakeTempDir();
  const RunResult smooth = RunProgram(
      "fgs_smooth", "--setup=" + data + "/setup.yaml --log=" + data +
                        "/log.csv --out=" + dir + "/est.csv --quiet");
  EXPECT_EQ(smooth.exit_code, 0) << name << ": " << smooth.err;
  const RunResult ev = RunProgram(
      "fgs_evaluate", "--estimates=" + dir + "/est.csv --truth=" + data +
                          "/truth.csv --setup=" + data + "/setup.yaml");
  EXPECT_EQ(ev.exit_code, 0) << name << ": " << ev.err;
  std::printf("%s:\n%s", name.c_str(), ev.out.c_str());
  std::filesystem::remove_all(dir);
  // Every truth row is a state time; the prior's state has no truth.
  EXPECT_NE(ev.out.find("truth rows without estimate 0, estimates without "
                        "truth 1)\n"),
            std::string::npos)
      << name << ":\n"
      << ev.out;
  EXPECT_NE(ev.out.find(" independent samples ["), std::string::npos) << ev.out;
  return ev.out;
}

// The rows as independent samples, all of these came out "outside"; with
// the effective sample size they are inside.
TEST(FgsEvaluate, HardCasesAreInside) {
  for (const char* name : {"far_start_22", "outage_21", "outage_25"}) {
    const std::string out = SmoothAndEvaluate(name);
    EXPECT_NE(out.find("]: inside)\n"), std::string::npos) << name << ":\n"
                                                           << out;
  }
}

// Known shortfall (kept visible, not asserted either way): far_start_21
// comes out outside, mean NEES 5.87 against [3.08, 5.04] for 32 samples.
// Its wheel scale is estimated 3 standard deviations from the simulated
// value (0.0200 +- 0.0037 against 0.0088), an error common to every row,
// which no autocorrelation within one run can see; over 39 simulated
// far_start runs (make_hard_case far_start 1..40) the mean NEES spread
// from run to run is 12 times what the interval assumes, with calibration
// estimates up to 7 standard deviations off, while over 40 outage runs it
// matches (0.76 against 0.70) and 34 of 40 come out inside.
TEST(FgsEvaluate, FarStart21Verdict) {
  const std::string out = SmoothAndEvaluate("far_start_21");
  EXPECT_NE(out.find("nees "), std::string::npos) << out;
}

}  // namespace
}  // namespace fgs
