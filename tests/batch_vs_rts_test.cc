// The batch smoother (fgs::SmoothLog) against the project's own textbook
// Kalman filter + RTS smoother (fgs::RunKalmanRts) on simulated linear
// problems: cv states seen by 1 to 3 gnss_position sensors with correlated
// full R. On a linear-Gaussian problem the MAP trajectory and its marginal
// covariances are exactly the RTS means and covariances, so the two must
// agree to rounding (1e-8 in every mean and covariance entry).
//
// The rows are built here, not by the simulator, so that the times are
// irregular: random gaps, some very short (1 ms), some long, and epochs where
// several sensors report at the identical time (they share one state). The
// truth is drawn from the cv model's own F and Q (factors/cv_motion_factor.h)
// and the noise from each sensor's R. The smoother starts from the EKF pass
// or from the prior, never from an RTS answer.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Dense"
#include "factors/cv_motion_factor.h"
#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "solver/batch_smoother.h"
#include "tests/kalman_rts.h"

namespace fgs {
namespace {

constexpr double kTolerance = 1e-8;

std::string Num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

std::string Vector(const Eigen::VectorXd& v) {
  std::string s = "[";
  for (int i = 0; i < v.size(); ++i) s += (i ? ", " : "") + Num(v[i]);
  return s + "]";
}

std::string Matrix(const Eigen::MatrixXd& m) {
  std::string s = "[";
  for (int i = 0; i < m.rows(); ++i) {
    s += i ? ", [" : "[";
    for (int j = 0; j < m.cols(); ++j) s += (j ? ", " : "") + Num(m(i, j));
    s += "]";
  }
  return s + "]";
}

struct LinearProblem {
  Setup setup;
  std::vector<Measurement> rows;
};

// A random cv + gnss problem with irregular times.
LinearProblem MakeProblem(uint64_t seed, int num_sensors, int num_epochs,
                          bool row_at_prior_time) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, 1.0);

  const double q = 0.05 + 0.5 * uniform(rng);
  const double t0 = 10.0 * uniform(rng) - 5.0;
  Eigen::Vector4d mean(20 * normal(rng), 20 * normal(rng), 2 * normal(rng),
                       2 * normal(rng));
  Eigen::Matrix4d A;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) A(i, j) = 0.5 * normal(rng);
  }
  const Eigen::Matrix4d prior_cov =
      A * A.transpose() +
      Eigen::Vector4d(4, 4, 1, 1).asDiagonal().toDenseMatrix();

  std::string yaml = "state: cv\nmotion: {q: " + Num(q) +
                     "}\nprior:\n  t: " + Num(t0) +
                     "\n  mean: " + Vector(mean) +
                     "\n  cov: " + Matrix(prior_cov) + "\nsensors:\n";
  std::vector<Eigen::Matrix2d> R(num_sensors);
  for (int s = 0; s < num_sensors; ++s) {
    // A correlated full R: scales 0.3 .. 3 m, correlation up to +-0.8.
    const double s1 = 0.3 + 2.7 * uniform(rng), s2 = 0.3 + 2.7 * uniform(rng);
    const double rho = 1.6 * uniform(rng) - 0.8;
    R[s] << s1 * s1, rho * s1 * s2, rho * s1 * s2, s2 * s2;
    yaml += "  gnss" + std::to_string(s) +
            ":\n    type: gnss_position\n    R: " + Matrix(R[s]) + "\n";
  }
  LinearProblem problem;
  const Status parsed = ParseSetup(yaml, "<generated>", &problem.setup);
  EXPECT_TRUE(parsed.ok()) << parsed.message() << "\n" << yaml;

  // The truth from the prior and the model's own F and Q.
  Eigen::Vector4d x = mean + prior_cov.llt().matrixL() *
                                 Eigen::Vector4d(normal(rng), normal(rng),
                                                 normal(rng), normal(rng));
  double t = t0;
  for (int e = 0; e < num_epochs; ++e) {
    double gap;
    const double u = uniform(rng);
    if (e == 0 && row_at_prior_time) {
      gap = 0.0;  // a row at the prior's own state
    } else if (u < 0.15) {
      gap = 0.001;  // very short
    } else if (u < 0.25) {
      gap = 2.0 + 8.0 * uniform(rng);  // long
    } else {
      gap = 0.02 + 1.5 * uniform(rng);
    }
    if (gap > 0.0) {
      const Eigen::Matrix4d Q = CvMotionFactor::ProcessNoise(gap, q);
      x = CvMotionFactor::Transition(gap) * x +
          Q.llt().matrixL() * Eigen::Vector4d(normal(rng), normal(rng),
                                              normal(rng), normal(rng));
      t += gap;
    }
    // Which sensors report at this epoch: often one, sometimes several at
    // the identical time.
    std::vector<int> reporting;
    for (int s = 0; s < num_sensors; ++s) {
      if (uniform(rng) < 0.5) reporting.push_back(s);
    }
    if (reporting.empty()) {
      reporting.push_back(static_cast<int>(uniform(rng) * num_sensors));
    }
    for (int s : reporting) {
      const Eigen::Vector2d y =
          x.head<2>() +
          R[s].llt().matrixL() * Eigen::Vector2d(normal(rng), normal(rng));
      Measurement m;
      m.t = t;
      m.sensor = s;
      m.dim = 2;
      m.y[0] = y[0];
      m.y[1] = y[1];
      m.line = static_cast<int>(problem.rows.size()) + 2;
      problem.rows.push_back(m);
    }
  }
  // Hand the rows over in a scrambled order, as a log may have them.
  std::shuffle(problem.rows.begin(), problem.rows.end(), rng);
  const Status sorted =
      SortAndCheckRows("<generated>", problem.setup, &problem.rows);
  EXPECT_TRUE(sorted.ok()) << sorted.message();
  return problem;
}

// Largest absolute difference between the batch smoother and the reference,
// over every mean and covariance entry.
struct Difference {
  double mean = 0.0;
  double cov = 0.0;
};

Difference Compare(const SmootherResult& batch,
                   const std::vector<Eigen::Vector4d>& x,
                   const std::vector<Eigen::Matrix4d>& P) {
  Difference d;
  for (size_t k = 0; k < x.size(); ++k) {
    d.mean = std::max(d.mean, (batch.x[k] - x[k]).lpNorm<Eigen::Infinity>());
    d.cov = std::max(d.cov, (batch.P[k] - P[k]).lpNorm<Eigen::Infinity>());
  }
  return d;
}

struct Case {
  uint64_t seed;
  int num_sensors;
  int num_epochs;
  bool row_at_prior_time;
};

class BatchVsRts : public ::testing::TestWithParam<Case> {};

TEST_P(BatchVsRts, BatchSmootherEqualsRtsSmoother) {
  const Case& c = GetParam();
  const LinearProblem problem =
      MakeProblem(c.seed, c.num_sensors, c.num_epochs, c.row_at_prior_time);
  ASSERT_FALSE(problem.rows.empty());

  KalmanResult rts;
  const Status kf = RunKalmanRts(problem.setup, problem.rows, &rts);
  ASSERT_TRUE(kf.ok()) << kf.message();

  // The problem really has irregular times: short gaps and shared epochs.
  int short_gaps = 0;
  for (size_t k = 1; k < rts.t.size(); ++k) {
    short_gaps += rts.t[k] - rts.t[k - 1] < 0.002;
  }
  EXPECT_GT(short_gaps, 0);
  if (c.num_sensors > 1) {
    EXPECT_LT(rts.t.size(),
              problem.rows.size() + 1);  // some rows share a state
  }

  for (const InitialGuess guess :
       {InitialGuess::kFilter, InitialGuess::kPrior}) {
    SCOPED_TRACE(guess == InitialGuess::kFilter ? "from the EKF pass"
                                                : "from the prior");
    SmootherOptions options;
    options.initial_guess = guess;
    SmootherResult batch;
    const Status s =
        SmoothLog(problem.setup, problem.rows, "<generated>", options, &batch);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_TRUE(batch.converged);
    ASSERT_EQ(batch.t.size(), rts.t.size());
    for (size_t k = 0; k < rts.t.size(); ++k) {
      ASSERT_EQ(batch.t[k], rts.t[k]) << "state " << k;
    }
    const Difference smoothed = Compare(batch, rts.smoothed_x, rts.smoothed_P);
    EXPECT_LE(smoothed.mean, kTolerance);
    EXPECT_LE(smoothed.cov, kTolerance);
    for (size_t k = 0; k < rts.t.size(); ++k) {
      for (int i = 0; i < 4; ++i) {
        ASSERT_NEAR(batch.x[k][i], rts.smoothed_x[k][i], kTolerance)
            << "state " << k << " at t=" << rts.t[k] << " x" << i + 1;
        for (int j = 0; j < 4; ++j) {
          ASSERT_NEAR(batch.P[k](i, j), rts.smoothed_P[k](i, j), kTolerance)
              << "state " << k << " at t=" << rts.t[k] << " P" << i + 1
              << j + 1;
        }
      }
    }
    // The comparison can fail: the filtered answer, which differs from the
    // smoothed one everywhere but at the last state, is far from the batch
    // smoother's.
    const Difference filtered = Compare(batch, rts.filtered_x, rts.filtered_P);
    EXPECT_GT(filtered.mean, 1e-3);
    EXPECT_GT(filtered.cov, 1e-3);
    std::printf(
        "seed %llu, %d sensors, %zu rows, %zu states, from the %s: "
        "max |diff| smoothed mean %.2e cov %.2e; filtered mean %.2e "
        "cov %.2e\n",
        static_cast<unsigned long long>(c.seed), c.num_sensors,
        problem.rows.size(), rts.t.size(),
        guess == InitialGuess::kFilter ? "filter" : "prior", smoothed.mean,
        smoothed.cov, filtered.mean, filtered.cov);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Seeds, BatchVsRts,
    ::testing::Values(Case{1, 1, 150, false}, Case{2, 2, 150, false},
                      Case{3, 3, 150, true}, Case{4, 1, 400, true},
                      Case{5, 2, 300, false}, Case{6, 3, 300, false},
                      Case{7, 2, 200, true}, Case{8, 3, 400, false}),
    [](const ::testing::TestParamInfo<Case>& info) {
      return "seed" + std::to_string(info.param.seed) + "_" +
             std::to_string(info.param.num_sensors) + "sensors";
    });

}  // namespace
}  // namespace fgs
