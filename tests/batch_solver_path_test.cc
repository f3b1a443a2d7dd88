// The batch smoother's two solvers (SmootherOptions::solver): by default
// (kCore) fgs's Levenberg-Marquardt on the square-root system (the solver
// core, solver/core/trust_region.h) from the EKF + RTS guess; kCeres runs
// Ceres's Levenberg-Marquardt from the same start (then the core from its
// answer, for the covariances). Both must give the same estimates and
// covariances on the nonlinear data/ scenarios, the core path must not call
// Ceres, and from a guess far from the optimum (the prior's mean) both must
// still converge, to the optimum found from the EKF + RTS guess.

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "factors/cv_motion_factor.h"
#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/trajectory.h"
#include "solver/batch_smoother.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

std::string Data(const std::string& scenario, const std::string& file) {
  return testing::SourceDir() + "/data/" + scenario + "/" + file;
}

struct Scenario {
  Setup setup;
  std::vector<Measurement> rows;
};

Scenario Load(const std::string& name) {
  Scenario s;
  Status status = LoadSetup(Data(name, "setup.yaml"), &s.setup);
  EXPECT_TRUE(status.ok()) << status.message();
  status = ReadLog(Data(name, "log.csv"), s.setup, &s.rows);
  EXPECT_TRUE(status.ok()) << status.message();
  return s;
}

SmootherResult Smooth(const Scenario& s, BatchSolver solver,
                      InitialGuess guess = InitialGuess::kSmoother) {
  SmootherOptions options;
  options.solver = solver;
  options.initial_guess = guess;
  SmootherResult result;
  const Status status = SmoothLog(s.setup, s.rows, "log.csv", options, &result);
  EXPECT_TRUE(status.ok()) << status.message();
  return result;
}

// The largest absolute difference of every state, covariance, parameter and
// parameter covariance; infinite if the shapes differ.
double LargestDifference(const SmootherResult& a, const SmootherResult& b) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (a.x.size() != b.x.size() || a.P.size() != b.P.size() ||
      a.parameters.size() != b.parameters.size()) {
    return kInf;
  }
  double d = 0.0;
  auto take = [&](const Eigen::MatrixXd& u, const Eigen::MatrixXd& v) {
    if (u.rows() != v.rows() || u.cols() != v.cols()) {
      d = kInf;
    } else if (u.size() > 0) {
      d = std::max(d, (u - v).cwiseAbs().maxCoeff());
    }
  };
  for (size_t k = 0; k < a.x.size(); ++k) {
    take(a.x[k], b.x[k]);
    take(a.P[k], b.P[k]);
  }
  for (size_t i = 0; i < a.parameters.size(); ++i) {
    take(a.parameters[i].value, b.parameters[i].value);
    take(a.parameters[i].cov, b.parameters[i].cov);
  }
  return d;
}

// The same, each difference in units of b's standard deviations: |dx_i| /
// sigma_i and |dP_ij| / (sigma_i sigma_j). The solver core stops when its
// Newton decrement (the gradient in the posterior's own scale) is below
// 1e-6, or its square below 2e-10 of the cost (core/trust_region.h), and
// then takes the last Gauss-Newton step: two paths then agree to a small
// fraction of a standard deviation, not to a fixed number of digits.
double LargestNormalizedDifference(const SmootherResult& a,
                                   const SmootherResult& b) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (a.x.size() != b.x.size() || a.P.size() != b.P.size() ||
      a.parameters.size() != b.parameters.size()) {
    return kInf;
  }
  double d = 0.0;
  auto take = [&](const Eigen::VectorXd& xa, const Eigen::MatrixXd& pa,
                  const Eigen::VectorXd& xb, const Eigen::MatrixXd& pb) {
    if (xa.size() != xb.size() || pa.rows() != pb.rows() ||
        pa.cols() != pb.cols() || pb.rows() != xb.size()) {
      d = kInf;
      return;
    }
    const Eigen::VectorXd sd = pb.diagonal().cwiseSqrt();
    for (int i = 0; i < xb.size(); ++i) {
      d = std::max(d, std::abs(xa[i] - xb[i]) / sd[i]);
      for (int j = 0; j < xb.size(); ++j) {
        d = std::max(d, std::abs(pa(i, j) - pb(i, j)) / (sd[i] * sd[j]));
      }
    }
  };
  for (size_t k = 0; k < a.x.size(); ++k) take(a.x[k], a.P[k], b.x[k], b.P[k]);
  for (size_t i = 0; i < a.parameters.size(); ++i) {
    take(a.parameters[i].value, a.parameters[i].cov, b.parameters[i].value,
         b.parameters[i].cov);
  }
  return d;
}

class NonlinearScenario : public ::testing::TestWithParam<const char*> {};

// radar (range-bearing and a gnss bias), beacons (ranges), turn (ct motion,
// a gyro bias random walk, wheel speed): the core from the EKF + RTS guess
// converges without Ceres, in a few steps (turn: more, its ct noise is held
// and moved in rounds), on the answer the Ceres path finds.
TEST_P(NonlinearScenario, CorePathSkipsCeresAndMatchesTheCeresPath) {
  const Scenario s = Load(GetParam());
  const SmootherResult core = Smooth(s, BatchSolver::kCore);
  const SmootherResult ceres = Smooth(s, BatchSolver::kCeres);
  EXPECT_TRUE(core.converged) << core.message;
  EXPECT_FALSE(core.used_ceres);
  EXPECT_NE(core.message.find("converged"), std::string::npos) << core.message;
  // Nonlinear: a step at least, and few from a good start.
  EXPECT_GE(core.linearizations, 2);
  EXPECT_LE(core.iterations, 30) << core.message;
  EXPECT_LE(core.final_cost, core.initial_cost);
  EXPECT_TRUE(ceres.converged) << ceres.message;
  EXPECT_TRUE(ceres.used_ceres);
  // Ceres's iterations, then at least the core's convergence test.
  EXPECT_GE(ceres.iterations, 2);
  EXPECT_GE(ceres.linearizations, 1);
  EXPECT_NEAR(core.initial_cost, ceres.initial_cost,
              1e-12 * ceres.initial_cost);
  EXPECT_NEAR(core.final_cost, ceres.final_cost, 1e-10 * ceres.final_cost);
  EXPECT_LT(LargestNormalizedDifference(core, ceres), 1e-5);
  EXPECT_LT(LargestDifference(core, ceres), 1e-5);
}

INSTANTIATE_TEST_SUITE_P(Data, NonlinearScenario,
                         ::testing::Values("radar", "beacons", "turn"));

// On a linear problem (data/gnss: cv and gnss_position) the EKF + RTS guess
// is the answer: one linearisation, whose undamped step is negligible
// (converged at the first Newton decrement).
TEST(BatchSolverPath, LinearProblemTakesOneLinearisation) {
  const Scenario s = Load("gnss");
  const SmootherResult r = Smooth(s, BatchSolver::kCore);
  EXPECT_TRUE(r.converged) << r.message;
  EXPECT_FALSE(r.used_ceres);
  EXPECT_EQ(r.linearizations, 1) << r.message;
  EXPECT_LE(r.iterations, 2) << r.message;
  const SmootherResult ceres = Smooth(s, BatchSolver::kCeres);
  EXPECT_LT(LargestDifference(r, ceres), 1e-8);
  EXPECT_LT(LargestNormalizedDifference(r, ceres), 1e-8);
}

// From the prior's mean (hundreds to thousands of standard deviations from
// the answer) both solvers must still converge, each to the optimum found
// from the EKF + RTS guess, and the core takes more steps than from the
// guess. (data/turn is left out: from the prior Ceres does not converge
// there in 500 iterations.)
class FarGuessScenario : public ::testing::TestWithParam<const char*> {};

TEST_P(FarGuessScenario, BothSolversConvergeToTheOptimumFromThePrior) {
  const Scenario s = Load(GetParam());
  const SmootherResult core =
      Smooth(s, BatchSolver::kCore, InitialGuess::kPrior);
  const SmootherResult ceres =
      Smooth(s, BatchSolver::kCeres, InitialGuess::kPrior);
  const SmootherResult from_guess = Smooth(s, BatchSolver::kCore);
  EXPECT_TRUE(core.converged) << core.message;
  EXPECT_FALSE(core.used_ceres);
  EXPECT_TRUE(ceres.converged) << ceres.message;
  EXPECT_TRUE(ceres.used_ceres);
  EXPECT_GT(core.iterations, from_guess.iterations);
  EXPECT_GT(core.initial_cost, from_guess.initial_cost);
  EXPECT_NEAR(core.final_cost, from_guess.final_cost,
              1e-9 * from_guess.final_cost);
  EXPECT_LT(LargestNormalizedDifference(core, ceres), 1e-5);
  EXPECT_LT(LargestNormalizedDifference(core, from_guess), 1e-5);
  EXPECT_LT(LargestNormalizedDifference(ceres, from_guess), 1e-5);
}

INSTANTIATE_TEST_SUITE_P(Data, FarGuessScenario,
                         ::testing::Values("radar", "beacons"));

// --max_iterations bounds the core's steps: data/turn needs several steps
// from its guess, so with one allowed it does not converge, and its one
// iteration is reported.
TEST(BatchSolverPath, MaxIterationsBoundsTheSolversSteps) {
  const Scenario s = Load("turn");
  SmootherOptions options;
  options.max_iterations = 1;
  options.allow_unconverged = true;
  SmootherResult r;
  const Status status = SmoothLog(s.setup, s.rows, "log.csv", options, &r);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_FALSE(r.converged);
  EXPECT_FALSE(r.used_ceres);
  EXPECT_EQ(r.iterations, 1);
  EXPECT_NE(r.message.find("did not converge in 1 iterations"),
            std::string::npos)
      << r.message;
  // The estimate is still finite, with its covariances.
  ASSERT_FALSE(r.x.empty());
  for (size_t k = 0; k < r.x.size(); ++k) {
    EXPECT_TRUE(r.x[k].allFinite()) << k;
    EXPECT_TRUE(r.P[k].allFinite()) << k;
  }
  options.allow_unconverged = false;
  const Status refused = SmoothLog(s.setup, s.rows, "log.csv", options, &r);
  EXPECT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("did not converge in 1 iterations"),
            std::string::npos)
      << refused.message();
  // Ceres's Levenberg-Marquardt is bounded the same way.
  options.solver = BatchSolver::kCeres;
  options.allow_unconverged = true;
  ASSERT_TRUE(SmoothLog(s.setup, s.rows, "log.csv", options, &r).ok());
  EXPECT_FALSE(r.converged);
  EXPECT_TRUE(r.used_ceres);
  EXPECT_NE(r.message.find("Ceres did not converge in 1 iterations"),
            std::string::npos)
      << r.message;
}

// The numbers of a CSV file, row by row, its header left out.
std::vector<std::vector<double>> Numbers(const std::string& path) {
  std::istringstream in(testing::ReadText(path));
  std::string line;
  std::getline(in, line);
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<double> row;
    std::istringstream fields(line);
    std::string field;
    while (std::getline(fields, field, ',')) row.push_back(std::stod(field));
    rows.push_back(std::move(row));
  }
  return rows;
}

// fgs_smooth --solver: the summary line tells which solver ran; both write
// the same estimates.
TEST(FgsSmoothSolver, SummaryNamesThePathAndTheEstimatesAgree) {
  const std::string dir = testing::MakeTempDir();
  const std::string flags = "--setup=" + Data("radar", "setup.yaml") +
                            " --log=" + Data("radar", "log.csv");
  const testing::RunResult a =
      testing::RunProgram("fgs_smooth", flags + " --out=" + dir + "/a.csv");
  const testing::RunResult c = testing::RunProgram(
      "fgs_smooth", flags + " --solver=ceres --out=" + dir + "/c.csv");
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(c.exit_code, 0) << c.err;
  // "smoothed N states from M rows in K iterations (converged[, Ceres])".
  EXPECT_NE(a.out.find(" iterations (converged)"), std::string::npos) << a.out;
  EXPECT_EQ(a.out.find("Ceres"), std::string::npos) << a.out;
  EXPECT_NE(c.out.find(" iterations (converged, Ceres)"), std::string::npos)
      << c.out;
  const std::vector<std::vector<double>> ea = Numbers(dir + "/a.csv");
  const std::vector<std::vector<double>> ec = Numbers(dir + "/c.csv");
  ASSERT_EQ(ea.size(), 601u);
  ASSERT_EQ(ea.size(), ec.size());
  double d = 0.0;
  for (size_t i = 0; i < ea.size(); ++i) {
    ASSERT_EQ(ea[i].size(), ec[i].size());
    EXPECT_EQ(ea[i][0], ec[i][0]);  // the same times
    for (size_t j = 0; j < ea[i].size(); ++j)
      d = std::max(d, std::abs(ea[i][j] - ec[i][j]));
  }
  EXPECT_LT(d, 1e-5);
  // In units of the standard deviations (see LargestNormalizedDifference).
  StateTable ta, tc;
  ASSERT_TRUE(ReadStateTable(dir + "/a.csv", 4, &ta).ok());
  ASSERT_TRUE(ReadStateTable(dir + "/c.csv", 4, &tc).ok());
  ASSERT_TRUE(ta.has_cov && tc.has_cov);
  SmootherResult ra, rc;
  ra.x = ta.x;
  ra.P = ta.P;
  rc.x = tc.x;
  rc.P = tc.P;
  EXPECT_LT(LargestNormalizedDifference(ra, rc), 1e-5);
}

// The cv motion cost's closed-form Jacobians (what every linearisation of
// the Gauss-Newton path evaluates) against automatic differentiation of the
// same residual: equal to rounding, residuals identical.
TEST(CvMotionCost, AnalyticJacobiansEqualAutomaticDifferentiation) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  for (double dt : {1e-3, 0.1, 1.0, 7.5}) {
    std::unique_ptr<ceres::CostFunction> analytic(
        CvMotionFactor::Create(dt, 0.3));
    std::unique_ptr<ceres::CostFunction> automatic(
        CvMotionFactor::CreateAutoDiff(dt, 0.3));
    double xa[4], xb[4];
    for (double& v : xa) v = u(rng);
    for (double& v : xb) v = u(rng);
    const double* x[] = {xa, xb};
    double r1[4], r2[4], ja1[16], jb1[16], ja2[16], jb2[16];
    double* j1[] = {ja1, jb1};
    double* j2[] = {ja2, jb2};
    ASSERT_TRUE(analytic->Evaluate(x, r1, j1));
    ASSERT_TRUE(automatic->Evaluate(x, r2, j2));
    for (int i = 0; i < 4; ++i) EXPECT_EQ(r1[i], r2[i]) << "dt=" << dt;
    for (int k = 0; k < 16; ++k) {
      EXPECT_NEAR(ja1[k], ja2[k], 1e-12 * (1.0 + std::abs(ja2[k])))
          << "dt=" << dt << " k=" << k;
      EXPECT_NEAR(jb1[k], jb2[k], 1e-12 * (1.0 + std::abs(jb2[k])))
          << "dt=" << dt << " k=" << k;
    }
    // Residuals only, and one Jacobian only.
    double r3[4], ja3[16];
    ASSERT_TRUE(analytic->Evaluate(x, r3, nullptr));
    double* j3[] = {ja3, nullptr};
    ASSERT_TRUE(analytic->Evaluate(x, r3, j3));
    for (int k = 0; k < 16; ++k) EXPECT_EQ(ja3[k], ja1[k]);
  }
}

}  // namespace
}  // namespace fgs
