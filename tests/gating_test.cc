// Chi-square gating (solver/core/gate.h): the test itself against dense
// algebra, the initial-guess filter's verdicts, the smoother's removal and
// report (GatedRows), and an integrated sensor's gated row.

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Dense"
#include "factors/motion_prediction.h"
#include "gtest/gtest.h"
#include "problems/factor_graph.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/batch_smoother.h"
#include "solver/core/gate.h"
#include "solver/initializer.h"

namespace fgs {
namespace {

Eigen::MatrixXd RandomSpd(int d, std::mt19937_64* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::MatrixXd a(d, d);
  for (int i = 0; i < d * d; ++i) a.data()[i] = n(*rng);
  return a * a.transpose() + 0.1 * Eigen::MatrixXd::Identity(d, d);
}

TEST(GateTest, NisMatchesDenseInnovationCovariance) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const int m = 1 + trial % 2, d = 4 + trial % 5;
    const Eigen::MatrixXd P = RandomSpd(d, &rng);
    Eigen::MatrixXd J(m, d);
    Eigen::VectorXd r(m);
    for (int i = 0; i < m * d; ++i) J.data()[i] = n(rng);
    for (int i = 0; i < m; ++i) r[i] = 3.0 * n(rng);
    const Eigen::MatrixXd S =
        J * P * J.transpose() + Eigen::MatrixXd::Identity(m, m);
    const double expected = r.dot(S.inverse() * r);
    const GateTest test = TestGate(r, J, P, 5.0);
    EXPECT_NEAR(test.nis, expected, 1e-10 * expected);
    EXPECT_EQ(test.passed, expected <= 5.0);
    EXPECT_EQ(test.threshold, 5.0);
    // Square-root information: U^T U = P^-1, U upper triangular.
    const Eigen::MatrixXd info = P.inverse();
    const Eigen::MatrixXd U = info.llt().matrixU();
    const GateTest sqrt_test = TestGateSqrtInformation(r, J, U, 5.0);
    EXPECT_NEAR(sqrt_test.nis, expected, 1e-8 * expected);
  }
}

TEST(GateTest, ThresholdIsTheChiSquareQuantileAndInfiniteWhenOff) {
  // chi2 with 2 dof: P(x) = 1 - exp(-x / 2), so the p-quantile is -2 ln(1-p).
  EXPECT_NEAR(GateThreshold(0.999, 2), -2.0 * std::log(0.001), 1e-9);
  EXPECT_NEAR(GateThreshold(0.99, 1), 6.634896601, 1e-6);
  EXPECT_TRUE(std::isinf(GateThreshold(0.0, 2)));
  const GateTest off =
      TestGate(Eigen::VectorXd::Constant(1, 1e6), Eigen::MatrixXd::Zero(1, 2),
               Eigen::MatrixXd::Identity(2, 2), GateThreshold(0.0, 1));
  EXPECT_TRUE(off.passed);
}

TEST(GateTest, NonFiniteResidualFails) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const GateTest test =
      TestGate(Eigen::VectorXd::Constant(1, nan), Eigen::MatrixXd::Zero(1, 2),
               Eigen::MatrixXd::Identity(2, 2), 10.0);
  EXPECT_FALSE(test.passed);
}

// TestGateAfterMotion on cv + a biased gnss (linear): the Kalman filter's
// innovation test in closed form, with the state-bias correlation.
TEST(GateTest, AfterMotionMatchesTheKalmanInnovation) {
  fgs::Setup setup;
  ASSERT_TRUE(ParseSetup(R"(state: cv
motion: {q: 0.3}
prior: {t: 0, mean: [0, 0, 1, 1], std: [1, 1, 1, 1]}
sensors:
  gnss: {type: gnss_position, R: [[0.5, 0.1], [0.1, 0.8]],
         bias: {model: constant, prior_std: [1, 1]}}
)",
                         "setup.yaml", &setup)
                  .ok());
  std::mt19937_64 rng(3);
  const double dt = 1.7;
  std::unique_ptr<ceres::CostFunction> motion(MakeMotionCost(setup, dt));
  Measurement m;
  m.t = dt;
  m.sensor = 0;
  m.dim = 2;
  m.y[0] = 3.1;
  m.y[1] = -0.4;
  const double no_offset[2] = {0.0, 0.0};
  std::unique_ptr<ceres::CostFunction> row(
      MakeMeasurementCost(setup, m, 0.0, no_offset));
  const Eigen::Vector4d xa(0.5, -0.2, 1.2, 0.3);
  const Eigen::Vector2d bias(0.4, -0.6);
  const Eigen::MatrixXd P = RandomSpd(6, &rng);  // [x_a, bias], correlated
  // Closed form: x_t = F x_a, [x_t; s] has covariance
  // [[F Pxx F' + Q, F Pxs], [Psx F', Pss]]; y = H x_t + s + noise.
  Eigen::Matrix4d F = Eigen::Matrix4d::Identity();
  F(0, 2) = F(1, 3) = dt;
  Eigen::Matrix4d Q;
  const Eigen::Matrix2d I2 = Eigen::Matrix2d::Identity();
  Q << dt * dt * dt / 3 * I2, dt * dt / 2 * I2, dt * dt / 2 * I2, dt * I2;
  Q *= 0.3;
  Eigen::MatrixXd T = Eigen::MatrixXd::Zero(6, 6);
  T.topLeftCorner(4, 4) = F;
  T.bottomRightCorner(2, 2) = I2;
  Eigen::MatrixXd Pt = T * P * T.transpose();
  Pt.topLeftCorner(4, 4) += Q;
  Eigen::MatrixXd HI = Eigen::MatrixXd::Zero(2, 6);
  HI.block(0, 0, 2, 2) = I2;
  HI.block(0, 4, 2, 2) = I2;
  const Eigen::Vector4d xt = F * xa;
  const Eigen::Vector2d v =
      Eigen::Vector2d(m.y[0], m.y[1]) - xt.head<2>() - bias;
  const Eigen::Matrix2d S = HI * Pt * HI.transpose() + setup.sensors[0].R;
  const double expected = v.dot(S.inverse() * v);

  const MotionModelInfo& model = *setup.motion;
  const GateTest test = TestGateAfterMotion(
      motion.get(), model, dt, xa.data(), *row, {nullptr, bias.data()}, 0,
      {false, true}, P, GateThreshold(0.99, 2));
  EXPECT_NEAR(test.nis, expected, 1e-9 * expected);
  EXPECT_EQ(test.passed, expected <= GateThreshold(0.99, 2));
  // The prediction the gate tests against: the motion model's mean, with
  // its transition and process noise.
  MotionPrediction prediction;
  ASSERT_TRUE(PredictMotion(motion.get(), model, xa.data(), dt, &prediction));
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(prediction.x[i], xt[i], 1e-12);
  EXPECT_LT((prediction.F - F).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((prediction.Q - Q).cwiseAbs().maxCoeff(), 1e-9 * Q.norm());
  // The bias held fixed: P is the state's alone.
  const GateTest fixed = TestGateAfterMotion(
      motion.get(), model, dt, xa.data(), *row, {nullptr, bias.data()}, 0,
      {false, false}, P.topLeftCorner(4, 4), 1e9);
  const Eigen::Matrix2d S_fixed =
      (F * P.topLeftCorner(4, 4) * F.transpose() + Q).topLeftCorner(2, 2) +
      setup.sensors[0].R;
  EXPECT_NEAR(fixed.nis, v.dot(S_fixed.inverse() * v), 1e-9 * fixed.nis);
  // The same time: no motion.
  const GateTest same =
      TestGateAfterMotion(nullptr, model, 0.0, xt.data(), *row,
                          {nullptr, bias.data()}, 0, {false, true}, Pt, 1e9);
  EXPECT_NEAR(
      same.nis,
      v.dot((HI * Pt * HI.transpose() + setup.sensors[0].R).inverse() * v),
      1e-9 * same.nis);
  // A covariance of the wrong size fails the gate rather than guessing.
  EXPECT_FALSE(TestGateAfterMotion(motion.get(), model, dt, xa.data(), *row,
                                   {nullptr, bias.data()}, 0, {false, true},
                                   P.topLeftCorner(4, 4), 1e9)
                   .passed);
}

constexpr char kGnssSetup[] = R"(
state: cv
motion: {q: 0.5}
prior:
  t: 0.0
  mean: [0, 0, 5, 2]
  std: [2, 2, 1, 1]
sensors:
  gnss:
    type: gnss_position
    std: [1.0, 1.0]
    gate: 0.999
)";

Setup Parse(const char* yaml) {
  Setup setup;
  const Status s = ParseSetup(yaml, "setup.yaml", &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return setup;
}

std::vector<Measurement> Simulated(const Setup& setup, double duration,
                                   uint64_t seed) {
  Simulation sim;
  const Status s = Simulate(setup, duration, seed, &sim);
  EXPECT_TRUE(s.ok()) << s.message();
  for (size_t i = 0; i < sim.rows.size(); ++i) {
    sim.rows[i].line = static_cast<int>(i) + 2;  // as if read from a file
  }
  return sim.rows;
}

TEST(FilterGate, GatesTheGrossErrorWithEveryInitialGuess) {
  const fgs::Setup setup = Parse(kGnssSetup);
  std::vector<Measurement> rows = Simulated(setup, 100.0, 3);
  rows[50].y[0] += 30.0;  // 30 sigma
  for (InitialGuess guess :
       {InitialGuess::kPrior, InitialGuess::kFilter, InitialGuess::kSmoother}) {
    FactorGraph graph;
    ASSERT_TRUE(BuildFactorGraph(setup, rows, "log.csv", &graph).ok());
    std::vector<GatedMeasurement> gated;
    InitializeStates(guess, &graph, &gated);
    ASSERT_EQ(gated.size(), 1u) << static_cast<int>(guess);
    EXPECT_EQ(graph.measurements[gated[0].measurement].row, 50);
    EXPECT_GT(gated[0].nis, gated[0].threshold);
    EXPECT_NEAR(gated[0].threshold, -2.0 * std::log(0.001), 1e-9);
    if (guess == InitialGuess::kPrior) {
      // The filter ran for the gate only: every state is at the prior mean.
      for (int k = 0; k < graph.num_states(); ++k) {
        EXPECT_EQ(Eigen::Map<const Eigen::Vector4d>(graph.state(k)),
                  setup.prior_mean);
      }
    }
  }
  // Without a gate nothing is gated.
  fgs::Setup ungated = setup;
  ungated.sensors[0].gate = 0.0;
  FactorGraph graph;
  ASSERT_TRUE(BuildFactorGraph(ungated, rows, "log.csv", &graph).ok());
  std::vector<GatedMeasurement> gated;
  InitializeStates(InitialGuess::kSmoother, &graph, &gated);
  EXPECT_TRUE(gated.empty());
}

TEST(FilterGate, SmootherRemovesReportsAndIgnoresGatedRows) {
  const fgs::Setup setup = Parse(kGnssSetup);
  const std::vector<Measurement> clean = Simulated(setup, 100.0, 4);
  std::vector<Measurement> a = clean, b = clean;
  a[20].y[1] += 25.0;
  b[20].y[1] -= 40.0;
  a[70].y[0] -= 25.0;
  b[70].y[0] += 60.0;
  SmootherResult ra, rb;
  ASSERT_TRUE(SmoothLog(setup, a, "log.csv", SmootherOptions(), &ra).ok());
  ASSERT_TRUE(SmoothLog(setup, b, "log.csv", SmootherOptions(), &rb).ok());
  ASSERT_EQ(ra.gated.total(), 2);
  ASSERT_EQ(ra.gated.rows().size(), 2u);
  EXPECT_EQ(ra.gated.rows()[0].row, 20);
  EXPECT_EQ(ra.gated.rows()[0].line, a[20].line);
  EXPECT_EQ(ra.gated.rows()[1].row, 70);
  EXPECT_EQ(ra.gated.rows()[0].sensor, 0);
  ASSERT_EQ(ra.gated.per_sensor().size(), 1u);
  EXPECT_EQ(ra.gated.per_sensor()[0], 2);
  EXPECT_EQ(ra.gated.count(0), 2);
  // The gated rows carry nothing: whatever their values, the same answer.
  ASSERT_EQ(rb.gated.total(), 2);
  ASSERT_EQ(ra.x.size(), rb.x.size());
  for (size_t k = 0; k < ra.x.size(); ++k) {
    EXPECT_EQ(ra.x[k], rb.x[k]) << k;
    EXPECT_EQ(ra.P[k], rb.P[k]) << k;
  }
  // And the answer is the smoother's on the log without those rows (which
  // has no states at their times: the cv motion over the merged interval is
  // the composition of the two, so the other states agree).
  std::vector<Measurement> without;
  for (size_t i = 0; i < clean.size(); ++i) {
    if (i != 20 && i != 70) without.push_back(clean[i]);
  }
  fgs::Setup ungated = setup;
  ungated.sensors[0].gate = 0.0;
  SmootherResult rw;
  ASSERT_TRUE(
      SmoothLog(ungated, without, "log.csv", SmootherOptions(), &rw).ok());
  ASSERT_EQ(rw.x.size() + 2, ra.x.size());
  size_t j = 0;
  for (size_t k = 0; k < ra.x.size(); ++k) {
    if (ra.t[k] != rw.t[j]) continue;
    EXPECT_LT((ra.x[k] - rw.x[j]).norm(), 1e-6) << "t=" << ra.t[k];
    EXPECT_LT((ra.P[k] - rw.P[j]).norm(), 1e-6) << "t=" << ra.t[k];
    ++j;
  }
  EXPECT_EQ(j, rw.x.size());
}

// An integrated sensor (distance, a two-state factor since its previous
// row): a gated row loses its own interval only; the next row still
// measures from the gated row's time.
constexpr char kOdometrySetup[] = R"(
state: ct
motion: {q_speed: 0.05, q_turn_rate: 0.002}
prior:
  t: 0.0
  mean: [0, 0, 8, 0.5, 0.05]
  std: [2, 2, 0.5, 0.1, 0.02]
sensors:
  gnss:
    type: gnss_position
    std: [2.0, 2.0]
    rate: 1.0
  wheel:
    type: distance
    std: [0.05]
    rate: 5.0
    gate: 0.999
)";

TEST(FilterGate, GatedDistanceRowLeavesTheNextIntervalIntact) {
  const fgs::Setup setup = Parse(kOdometrySetup);
  const std::vector<Measurement> clean = Simulated(setup, 60.0, 5);
  const int wheel = setup.FindSensor("wheel");
  // The 40th wheel row, and the next wheel row after it.
  int bad = -1, next = -1, count = 0;
  for (size_t i = 0; i < clean.size(); ++i) {
    if (clean[i].sensor != wheel) continue;
    if (bad >= 0 && next < 0) next = static_cast<int>(i);
    if (++count == 40) bad = static_cast<int>(i);
  }
  ASSERT_GE(next, 0);
  std::vector<Measurement> a = clean, b = clean;
  a[bad].y[0] += 1.5;  // 30 sigma
  b[bad].y[0] -= 3.0;
  SmootherResult ra, rb, rc;
  ASSERT_TRUE(SmoothLog(setup, a, "log.csv", SmootherOptions(), &ra).ok());
  ASSERT_TRUE(SmoothLog(setup, b, "log.csv", SmootherOptions(), &rb).ok());
  ASSERT_TRUE(SmoothLog(setup, clean, "log.csv", SmootherOptions(), &rc).ok());
  ASSERT_EQ(ra.gated.total(), 1);
  ASSERT_EQ(ra.gated.rows().size(), 1u);
  EXPECT_EQ(ra.gated.rows()[0].row, bad);
  ASSERT_EQ(rb.gated.total(), 1);
  EXPECT_EQ(rc.gated.total(), 0);
  for (size_t k = 0; k < ra.x.size(); ++k) EXPECT_EQ(ra.x[k], rb.x[k]) << k;
  // Had the next row's interval been moved back to the gated row's start,
  // it would claim one interval's distance over two: the speed there would
  // be off by half (4 m/s). It stays within a few sigma of the clean run.
  for (size_t k = 0; k < ra.x.size(); ++k) {
    EXPECT_LT(std::abs(ra.x[k][2] - rc.x[k][2]),
              5.0 * std::sqrt(ra.P[k](2, 2)) + 1e-9)
        << "t=" << ra.t[k];
  }
}

// The filter's side of it: an integrated gyro (heading_change: h is the
// heading change between the interval's two ends). If the filter did not
// restart the interval's clone at the gated row, the next row would be
// predicted over two intervals (omega dt = 0.01 rad off, 10 sigma, with a
// turn rate the motion model holds nearly constant) and gated too.
constexpr char kGyroSetup[] = R"(
state: ct
motion: {q_speed: 0.05, q_turn_rate: 1.0e-6}
prior:
  t: 0.0
  mean: [0, 0, 8, 0.5, 0.05]
  std: [2, 2, 0.5, 0.1, 0.02]
sensors:
  gnss:
    type: gnss_position
    std: [2.0, 2.0]
    rate: 1.0
  gyro:
    type: heading_change
    std: [0.001]
    rate: 5.0
    gate: 0.999
)";

TEST(FilterGate, GatedHeadingChangeRowRestartsTheFiltersInterval) {
  const fgs::Setup setup = Parse(kGyroSetup);
  std::vector<Measurement> rows = Simulated(setup, 30.0, 6);
  const int gyro = setup.FindSensor("gyro");
  int bad = -1, count = 0;
  for (size_t i = 0; i < rows.size() && bad < 0; ++i) {
    if (rows[i].sensor == gyro && ++count == 60) bad = static_cast<int>(i);
  }
  ASSERT_GE(bad, 0);
  rows[bad].y[0] += 0.05;  // 50 sigma
  FactorGraph graph;
  ASSERT_TRUE(BuildFactorGraph(setup, rows, "log.csv", &graph).ok());
  std::vector<GatedMeasurement> gated;
  InitializeStates(InitialGuess::kFilter, &graph, &gated);
  ASSERT_EQ(gated.size(), 1u);
  EXPECT_EQ(graph.measurements[gated[0].measurement].row, bad);
}

}  // namespace
}  // namespace fgs
