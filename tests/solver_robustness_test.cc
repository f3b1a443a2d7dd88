// The solver core on logs that used to defeat it (issue: one solver core):
// a ct vehicle parked for ten minutes, the same log in millimetres, rows
// 20 us apart, and an iteration ceiling that must be reported as a failure.
//
// The drive is simulated here, independently of fgs's simulator: 60 s of
// driving, 600 s parked, 60 s of driving, with wheel speed and yaw rate at
// 10 Hz and gnss at 1 Hz.

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "solver/batch_smoother.h"

namespace fgs {
namespace {

struct Drive {
  Setup setup;
  std::vector<Measurement> rows;
  std::vector<double> truth_t;
  std::vector<Eigen::Vector2d> truth_p;
};

// unit: metres per unit of length (1: m, 1000: mm). gnss_offset: the gnss
// rows' time minus the odometry rows' time.
Drive ParkedDrive(uint64_t seed, double unit, double gnss_offset) {
  Drive d;
  const std::string u2 = std::to_string(0.5 * unit * unit);
  const std::string s3 = std::to_string(3.0 * unit);
  const std::string s2 = std::to_string(2.0 * unit);
  const std::string wheel = std::to_string(0.05 * unit);
  const std::string gnss = std::to_string(1.0 * unit);
  const std::string yaml =
      "state: ct\nmotion: {q_speed: " + u2 +
      ", q_turn_rate: 0.001}\n"
      "prior: {t: 0, mean: [0, 0, 0, 0.3, 0], std: [" +
      s3 + ", " + s3 + ", " + s2 +
      ", 0.5, 0.05]}\n"
      "sensors:\n"
      "  wheel: {type: speed, std: [" +
      wheel +
      "], scale: {model: constant, prior_std: [0.05]}}\n"
      "  gyro: {type: yaw_rate, std: [0.005], bias: {model: random_walk, q: "
      "1.0e-8, prior_std: [0.01]}}\n"
      "  gnss: {type: gnss_position, std: [" +
      gnss + ", " + gnss + "]}\n";
  const Status s = ParseSetup(yaml, "parked.yaml", &d.setup);
  EXPECT_TRUE(s.ok()) << s.message();
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  double x = 0.0, y = 0.0, v = 0.0, phi = 0.3, w = 0.0;
  const double h = 0.01;
  int line = 2;
  for (int k = 1; k <= 72000; ++k) {
    const double t = k * h;
    double vt = 4.0, wt = 0.02;
    if (t >= 60.0 && t < 660.0) vt = wt = 0.0;
    if (t >= 660.0) vt = 6.0, wt = -0.03;
    v += (vt - v) * h / 2.0;
    w += (wt - w) * h;
    if (t >= 60.0 && t < 660.0 && std::abs(v) < 1e-3) v = w = 0.0;
    x += v * std::cos(phi) * h;
    y += v * std::sin(phi) * h;
    phi += w * h;
    if (k % 10 == 0) {
      Measurement m;
      m.t = t;
      m.dim = 1;
      m.sensor = 0;
      m.y[0] = (v + 0.05 * normal(rng)) * unit;
      m.line = line++;
      d.rows.push_back(m);
      m.sensor = 1;
      m.y[0] = w + 0.005 * normal(rng);
      m.line = line++;
      d.rows.push_back(m);
      d.truth_t.push_back(t);
      d.truth_p.emplace_back(x * unit, y * unit);
    }
    if (k % 100 == 0) {
      Measurement m;
      m.t = t + gnss_offset;
      m.dim = 2;
      m.sensor = 2;
      m.y[0] = (x + normal(rng)) * unit;
      m.y[1] = (y + normal(rng)) * unit;
      m.line = line++;
      d.rows.push_back(m);
    }
  }
  const Status sorted = SortAndCheckRows("parked.csv", d.setup, &d.rows);
  EXPECT_TRUE(sorted.ok()) << sorted.message();
  return d;
}

double PositionRmse(const Drive& d, const SmootherResult& r) {
  double sum = 0.0;
  int n = 0;
  size_t j = 0;
  for (size_t i = 0; i < d.truth_t.size(); ++i) {
    while (j < r.t.size() && r.t[j] < d.truth_t[i]) ++j;
    if (j == r.t.size() || r.t[j] != d.truth_t[i]) continue;
    sum += (r.x[j].head<2>() - d.truth_p[i]).squaredNorm();
    ++n;
  }
  EXPECT_GT(n, 7000);
  return std::sqrt(sum / n);
}

SmootherResult Smooth(const Drive& d) {
  SmootherResult r;
  const Status s = SmoothLog(d.setup, d.rows, "parked.csv", {}, &r);
  EXPECT_TRUE(s.ok()) << s.message();
  return r;
}

TEST(SolverRobustness, ParkedTenMinutesConvergesWithoutFalseIndeterminacy) {
  const Drive d = ParkedDrive(1, 1.0, 0.0);
  const SmootherResult r = Smooth(d);
  EXPECT_TRUE(r.converged) << r.message;
  EXPECT_LT(r.iterations, 150);
  EXPECT_LT(PositionRmse(d, r), 0.5);
  // Every state has a finite, positive covariance (the determinacy test
  // found nothing undetermined at rest).
  for (const Eigen::MatrixXd& P : r.P) {
    ASSERT_TRUE(P.allFinite());
    EXPECT_GT(P.diagonal().minCoeff(), 0.0);
  }
}

TEST(SolverRobustness, MillimetresConvergeLikeMetres) {
  const SmootherResult m = Smooth(ParkedDrive(2, 1.0, 0.0));
  const SmootherResult mm = Smooth(ParkedDrive(2, 1000.0, 0.0));
  ASSERT_TRUE(m.converged) << m.message;
  ASSERT_TRUE(mm.converged) << mm.message;
  // The same whitened problem: the same cost and the same path.
  EXPECT_NEAR(mm.final_cost, m.final_cost, 1e-6 * m.final_cost);
  EXPECT_LE(std::abs(mm.iterations - m.iterations), 5);
  ASSERT_EQ(m.t.size(), mm.t.size());
  double worst = 0.0;
  for (size_t k = 0; k < m.t.size(); ++k) {
    const double sigma = std::sqrt(m.P[k](0, 0));
    worst = std::max(worst, std::abs(mm.x[k][0] / 1000.0 - m.x[k][0]) / sigma);
  }
  EXPECT_LT(worst, 1e-4) << "largest difference, in position sigmas";
}

TEST(SolverRobustness, RowsTwentyMicrosecondsApartShareAStateAndConverge) {
  const Drive apart = ParkedDrive(3, 1.0, 2e-5);
  const Drive together = ParkedDrive(3, 1.0, 0.0);
  const SmootherResult a = Smooth(apart);
  const SmootherResult b = Smooth(together);
  ASSERT_TRUE(a.converged) << a.message;
  ASSERT_TRUE(b.converged) << b.message;
  // No state 20 us from another: the gnss rows share the odometry states.
  EXPECT_EQ(a.num_states, b.num_states);
  // Each gnss row is predicted 20 us back: the optimum hardly moves.
  EXPECT_NEAR(a.final_cost, b.final_cost, 1e-3 * b.final_cost);
  EXPECT_LT(PositionRmse(apart, a), 0.5);
}

TEST(SolverRobustness, AnIterationCeilingIsAFailureNotConvergence) {
  const Drive d = ParkedDrive(4, 1.0, 0.0);
  SmootherOptions o;
  o.max_iterations = 3;
  SmootherResult r;
  const Status s = SmoothLog(d.setup, d.rows, "parked.csv", o, &r);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("did not converge in 3 iterations"),
            std::string::npos)
      << s.message();
  o.allow_unconverged = true;
  ASSERT_TRUE(SmoothLog(d.setup, d.rows, "parked.csv", o, &r).ok());
  EXPECT_FALSE(r.converged);
}

}  // namespace
}  // namespace fgs
