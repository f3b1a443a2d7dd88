// The batch smoother's two solver paths (SmootherOptions::solver): by default
// (kAuto) Gauss-Newton in square-root form from the EKF + RTS guess, Ceres
// only if that does not settle; kCeres forces Ceres first. Both must give the
// same estimates and covariances on the nonlinear data/ scenarios, the auto
// path must not call Ceres there, and from a guess far from the optimum (the
// prior's mean) the auto path must fall back to Ceres and still converge, to
// exactly what the forced Ceres path gives from that guess.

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

class NonlinearScenario : public ::testing::TestWithParam<const char*> {};

// radar (range-bearing and a gnss bias), beacons (ranges), turn (ct motion,
// a gyro bias random walk, wheel speed): Gauss-Newton from the EKF + RTS
// guess settles without Ceres, on the answer the Ceres path finds.
TEST_P(NonlinearScenario, AutoPathSkipsCeresAndMatchesTheCeresPath) {
  const Scenario s = Load(GetParam());
  const SmootherResult automatic = Smooth(s, BatchSolver::kAuto);
  const SmootherResult ceres = Smooth(s, BatchSolver::kCeres);
  EXPECT_TRUE(automatic.converged);
  EXPECT_FALSE(automatic.used_ceres);
  EXPECT_EQ(automatic.ceres_iterations, 0);
  EXPECT_TRUE(automatic.summary.iterations.empty());
  EXPECT_EQ(automatic.summary.termination_type, ceres::CONVERGENCE);
  EXPECT_GE(automatic.gauss_newton_passes, 2);  // nonlinear: a step at least
  EXPECT_LE(automatic.gauss_newton_passes, 6);
  EXPECT_LE(automatic.final_cost, automatic.summary.initial_cost);
  EXPECT_TRUE(ceres.converged);
  EXPECT_TRUE(ceres.used_ceres);
  EXPECT_GE(ceres.ceres_iterations, 1);
  EXPECT_GE(ceres.gauss_newton_passes, 1);
  EXPECT_NEAR(automatic.final_cost, ceres.final_cost, 1e-10 * ceres.final_cost);
  EXPECT_LT(LargestDifference(automatic, ceres), 1e-8);
}

INSTANTIATE_TEST_SUITE_P(Data, NonlinearScenario,
                         ::testing::Values("radar", "beacons", "turn"));

// On a linear problem (data/gnss: cv and gnss_position) the EKF + RTS guess
// is the answer: one linearisation, whose step is negligible.
TEST(BatchSolverPath, LinearProblemTakesOneLinearisation) {
  const Scenario s = Load("gnss");
  const SmootherResult r = Smooth(s, BatchSolver::kAuto);
  EXPECT_TRUE(r.converged);
  EXPECT_FALSE(r.used_ceres);
  EXPECT_EQ(r.gauss_newton_passes, 1);
  EXPECT_LT(LargestDifference(r, Smooth(s, BatchSolver::kCeres)), 1e-8);
}

// From the prior's mean (hundreds to thousands of standard deviations from
// the answer) Gauss-Newton does not contract: the auto path puts the guess
// back and lets Ceres solve from it, which gives exactly the forced Ceres
// path's answer, and the optimum found from the EKF + RTS guess.
// (data/turn is left out: from the prior Ceres does not converge there in
// 500 iterations on either path.)
class FarGuessScenario : public ::testing::TestWithParam<const char*> {};

TEST_P(FarGuessScenario, FallsBackToCeresAndConverges) {
  const Scenario s = Load(GetParam());
  const SmootherResult automatic =
      Smooth(s, BatchSolver::kAuto, InitialGuess::kPrior);
  const SmootherResult ceres =
      Smooth(s, BatchSolver::kCeres, InitialGuess::kPrior);
  EXPECT_TRUE(automatic.converged);
  EXPECT_TRUE(automatic.used_ceres);
  EXPECT_GT(automatic.ceres_iterations, 2);
  EXPECT_EQ(automatic.ceres_iterations, ceres.ceres_iterations);
  // The attempt's linearisations are counted too.
  EXPECT_GT(automatic.gauss_newton_passes, ceres.gauss_newton_passes);
  EXPECT_LT(LargestDifference(automatic, ceres), 1e-12);
  const SmootherResult from_guess = Smooth(s, BatchSolver::kAuto);
  EXPECT_LT(LargestDifference(automatic, from_guess), 1e-7);
}

INSTANTIATE_TEST_SUITE_P(Data, FarGuessScenario,
                         ::testing::Values("radar", "beacons"));

// --max_iterations bounds the Gauss-Newton steps as well: data/turn needs
// four steps from its guess, so with one allowed Ceres runs, and its one
// iteration is reported as not converged.
TEST(BatchSolverPath, MaxIterationsBoundsTheGaussNewtonSteps) {
  const Scenario s = Load("turn");
  SmootherOptions options;
  options.max_iterations = 1;
  options.allow_unconverged = true;
  SmootherResult r;
  const Status status = SmoothLog(s.setup, s.rows, "log.csv", options, &r);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_FALSE(r.converged);
  EXPECT_TRUE(r.used_ceres);
  EXPECT_EQ(r.ceres_iterations, 1);
  options.allow_unconverged = false;
  const Status refused = SmoothLog(s.setup, s.rows, "log.csv", options, &r);
  EXPECT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("did not converge in 1 iterations"),
            std::string::npos)
      << refused.message();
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

// fgs_smooth --solver: the summary line tells which path ran; both write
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
  EXPECT_NE(a.out.find("in 0 Ceres iterations and "), std::string::npos)
      << a.out;
  EXPECT_NE(a.out.find("(converged)"), std::string::npos) << a.out;
  EXPECT_EQ(c.out.find("in 0 Ceres iterations"), std::string::npos) << c.out;
  EXPECT_NE(c.out.find("(converged)"), std::string::npos) << c.out;
  const std::vector<std::vector<double>> ea = Numbers(dir + "/a.csv");
  const std::vector<std::vector<double>> ec = Numbers(dir + "/c.csv");
  ASSERT_EQ(ea.size(), 601u);
  ASSERT_EQ(ea.size(), ec.size());
  double d = 0.0;
  for (size_t i = 0; i < ea.size(); ++i) {
    ASSERT_EQ(ea[i].size(), ec[i].size());
    for (size_t j = 0; j < ea[i].size(); ++j)
      d = std::max(d, std::abs(ea[i][j] - ec[i][j]));
  }
  EXPECT_LT(d, 1e-8);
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
