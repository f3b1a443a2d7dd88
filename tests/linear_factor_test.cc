// LinearFactor, residual = r0 + sum_i J_i wrap(x_i - x0_i), and the factors
// made from it: the Gaussian prior L (x - mean), L^T L = cov^-1, and the
// random-walk between-factor L (s_b - s_a), L^T L = (Q dt)^-1.

#include "factors/linear_factor.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "ceres/cost_function.h"
#include "factors/angles.h"
#include "factors/random_walk_cost.h"
#include "gtest/gtest.h"

namespace fgs {
namespace {

using RowMajor =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

Eigen::MatrixXd Gaussian(std::mt19937& rng, int rows, int cols) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::MatrixXd m(rows, cols);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) m(i, j) = n(rng);
  }
  return m;
}

// Evaluates with Jacobians for every block; returns them column-major.
Eigen::VectorXd Evaluate(const ceres::CostFunction& cost,
                         const std::vector<Eigen::VectorXd>& x,
                         std::vector<Eigen::MatrixXd>* jacobians) {
  const int m = cost.num_residuals();
  std::vector<const double*> params;
  for (const auto& b : x) params.push_back(b.data());
  Eigen::VectorXd r(m);
  std::vector<RowMajor> storage;
  std::vector<double*> jac;
  for (const auto& b : x) storage.emplace_back(m, b.size());
  for (auto& s : storage) jac.push_back(s.data());
  EXPECT_TRUE(cost.Evaluate(params.data(), r.data(),
                            jacobians != nullptr ? jac.data() : nullptr));
  if (jacobians != nullptr) {
    jacobians->assign(storage.begin(), storage.end());
  }
  return r;
}

Eigen::MatrixXd UpperSqrtInformation(const Eigen::MatrixXd& cov) {
  const Eigen::MatrixXd info =
      cov.llt().solve(Eigen::MatrixXd::Identity(cov.rows(), cov.cols()));
  return info.llt().matrixU();
}

TEST(LinearFactor, ResidualAndJacobianValues) {
  std::mt19937 rng(1);
  std::vector<LinearFactor::Block> blocks(2);
  blocks[0].jacobian = Gaussian(rng, 4, 3);
  blocks[0].x0 = Gaussian(rng, 3, 1);
  blocks[1].jacobian = Gaussian(rng, 4, 2);
  blocks[1].x0 = Gaussian(rng, 2, 1);
  const Eigen::VectorXd r0 = Gaussian(rng, 4, 1);
  const LinearFactor f(blocks, r0);
  ASSERT_EQ(f.num_residuals(), 4);
  ASSERT_EQ(f.parameter_block_sizes(), (std::vector<int32_t>{3, 2}));
  for (int trial = 0; trial < 5; ++trial) {
    const std::vector<Eigen::VectorXd> x = {Gaussian(rng, 3, 1),
                                            Gaussian(rng, 2, 1)};
    std::vector<Eigen::MatrixXd> jac;
    const Eigen::VectorXd r = Evaluate(f, x, &jac);
    const Eigen::VectorXd expected =
        r0 + blocks[0].jacobian * (x[0] - blocks[0].x0) +
        blocks[1].jacobian * (x[1] - blocks[1].x0);
    EXPECT_LT((r - expected).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_EQ(jac[0], blocks[0].jacobian);
    EXPECT_EQ(jac[1], blocks[1].jacobian);
    // Without Jacobians, the same residual.
    EXPECT_EQ(Evaluate(f, x, nullptr), r);
  }
  // At the linearisation point the residual is r0.
  EXPECT_LT((Evaluate(f, {blocks[0].x0, blocks[1].x0}, nullptr) - r0)
                .cwiseAbs()
                .maxCoeff(),
            1e-15);
}

// Ceres may ask for the Jacobian of some blocks only (e.g. a constant one).
TEST(LinearFactor, JacobianOfSomeBlocksOnly) {
  std::mt19937 rng(2);
  std::vector<LinearFactor::Block> blocks(2);
  blocks[0].jacobian = Gaussian(rng, 2, 2);
  blocks[0].x0 = Gaussian(rng, 2, 1);
  blocks[1].jacobian = Gaussian(rng, 2, 3);
  blocks[1].x0 = Gaussian(rng, 3, 1);
  const LinearFactor f(blocks, Eigen::VectorXd::Zero(2));
  const Eigen::VectorXd x0 = Gaussian(rng, 2, 1), x1 = Gaussian(rng, 3, 1);
  const double* params[] = {x0.data(), x1.data()};
  double r[2];
  RowMajor j1(2, 3);
  double* jac[] = {nullptr, j1.data()};
  ASSERT_TRUE(f.Evaluate(params, r, jac));
  EXPECT_EQ(Eigen::MatrixXd(j1), blocks[1].jacobian);
}

// The angle components of x - x0 are wrapped to (-pi, pi]; the others not.
TEST(LinearFactor, WrapsAngleComponentsOfTheDifference) {
  std::vector<LinearFactor::Block> blocks(1);
  blocks[0].jacobian = Eigen::MatrixXd::Identity(3, 3);
  blocks[0].x0 = Eigen::Vector3d(0.0, kPi - 0.05, 0.0);
  blocks[0].is_angle = {false, true, false};
  const LinearFactor f(blocks, Eigen::VectorXd::Zero(3));
  struct Case {
    double x1;  // the angle
    double expected;
  };
  for (const Case& c :
       {Case{-kPi + 0.05, 0.1}, Case{kPi - 0.05, 0.0},
        Case{kPi - 0.05 + 4 * kPi, 0.0}, Case{kPi - 0.05 - 3 * kPi, kPi},
        Case{0.0, -(kPi - 0.05)}}) {
    const Eigen::VectorXd r =
        Evaluate(f, {Eigen::Vector3d(7.0, c.x1, -2.0 * kPi)}, nullptr);
    EXPECT_NEAR(r[1], c.expected, 1e-12) << "x1 = " << c.x1;
    // Non-angle components are not wrapped, even beyond pi.
    EXPECT_DOUBLE_EQ(r[0], 7.0);
    EXPECT_DOUBLE_EQ(r[2], -2.0 * kPi);
  }
  // The wrap does not change the Jacobian.
  std::vector<Eigen::MatrixXd> jac;
  Evaluate(f, {Eigen::Vector3d(0.0, -kPi + 0.05, 0.0)}, &jac);
  EXPECT_EQ(jac[0], Eigen::MatrixXd(Eigen::MatrixXd::Identity(3, 3)));
}

// x ~ N(mean, cov): residual L (x - mean), Jacobian L, L upper with
// L^T L = cov^-1, so |r|^2 = (x - mean)^T cov^-1 (x - mean).
TEST(MakeGaussianPrior, ResidualJacobianAndWhitening) {
  std::mt19937 rng(3);
  for (int n : {1, 2, 4, 5}) {
    const Eigen::MatrixXd a = Gaussian(rng, n, n);
    const Eigen::MatrixXd cov =
        a * a.transpose() + 0.3 * Eigen::MatrixXd::Identity(n, n);
    const Eigen::VectorXd mean = Gaussian(rng, n, 1);
    std::unique_ptr<ceres::CostFunction> prior(MakeGaussianPrior(mean, cov));
    ASSERT_EQ(prior->num_residuals(), n);
    ASSERT_EQ(prior->parameter_block_sizes(), (std::vector<int32_t>{n}));
    const Eigen::MatrixXd l = UpperSqrtInformation(cov);
    const Eigen::VectorXd x = Gaussian(rng, n, 1);
    std::vector<Eigen::MatrixXd> jac;
    const Eigen::VectorXd r = Evaluate(*prior, {x}, &jac);
    EXPECT_LT((r - l * (x - mean)).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_LT((jac[0] - l).cwiseAbs().maxCoeff(), 1e-10);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < i; ++j) EXPECT_EQ(jac[0](i, j), 0.0) << "upper";
    }
    const Eigen::VectorXd e = x - mean;
    const double mahalanobis = e.dot(cov.llt().solve(e));
    EXPECT_NEAR(r.squaredNorm(), mahalanobis, 1e-10 * mahalanobis);
  }
}

// A ct prior with heading mean pi - 0.05: a heading of -pi + 0.05 is 0.1
// away, not 2 pi - 0.1.
TEST(MakeGaussianPrior, WrapsTheHeading) {
  const Eigen::VectorXd mean =
      (Eigen::VectorXd(5) << 1.0, 2.0, 5.0, kPi - 0.05, 0.1).finished();
  const Eigen::VectorXd sd =
      (Eigen::VectorXd(5) << 2.0, 2.0, 0.5, 0.1, 0.02).finished();
  std::unique_ptr<ceres::CostFunction> prior(MakeGaussianPrior(
      mean, sd.cwiseAbs2().asDiagonal(), {false, false, false, true, false}));
  Eigen::VectorXd x = mean;
  x[3] = -kPi + 0.05;
  const Eigen::VectorXd r = Evaluate(*prior, {x}, nullptr);
  EXPECT_NEAR(r[3], 0.1 / 0.1, 1e-12);
  EXPECT_NEAR(r.squaredNorm(), 1.0, 1e-12);
  // Without is_angle the same difference is 2 pi - 0.1.
  std::unique_ptr<ceres::CostFunction> plain(
      MakeGaussianPrior(mean, sd.cwiseAbs2().asDiagonal()));
  EXPECT_NEAR(Evaluate(*plain, {x}, nullptr)[3], (-kTwoPi + 0.1) / 0.1, 1e-9);
}

// s_b = s_a + q, q ~ N(0, Q dt): residual L (s_b - s_a), L^T L = (Q dt)^-1;
// Jacobians -L and L.
TEST(RandomWalkCost, ResidualJacobianAndWhitening) {
  std::mt19937 rng(4);
  for (int n : {1, 2, 3}) {
    for (double dt : {1e-3, 0.1, 2.5}) {
      const Eigen::MatrixXd a = Gaussian(rng, n, n);
      const Eigen::MatrixXd q =
          1e-4 * (a * a.transpose() + 0.3 * Eigen::MatrixXd::Identity(n, n));
      std::unique_ptr<ceres::CostFunction> f(MakeRandomWalkFactor(q, dt));
      ASSERT_EQ(f->num_residuals(), n);
      ASSERT_EQ(f->parameter_block_sizes(), (std::vector<int32_t>{n, n}));
      const Eigen::MatrixXd l = UpperSqrtInformation(q * dt);
      const RandomWalkCost walk(q, dt);
      EXPECT_LT((walk.sqrt_information() - l).cwiseAbs().maxCoeff(),
                1e-12 * l.cwiseAbs().maxCoeff());
      const Eigen::VectorXd sa = Gaussian(rng, n, 1), sb = Gaussian(rng, n, 1);
      std::vector<Eigen::MatrixXd> jac;
      const Eigen::VectorXd r = Evaluate(*f, {sa, sb}, &jac);
      const double scale = l.cwiseAbs().maxCoeff();
      EXPECT_LT((r - l * (sb - sa)).cwiseAbs().maxCoeff(), 1e-10 * scale);
      EXPECT_LT((jac[0] + l).cwiseAbs().maxCoeff(), 1e-10 * scale);
      EXPECT_LT((jac[1] - l).cwiseAbs().maxCoeff(), 1e-10 * scale);
      const Eigen::VectorXd d = sb - sa;
      const double expected = d.dot((q * dt).llt().solve(d));
      EXPECT_NEAR(r.squaredNorm(), expected, 1e-9 * expected);
      // Equal states cost nothing, wherever they are.
      EXPECT_LT(Evaluate(*f, {sa, sa}, nullptr).cwiseAbs().maxCoeff(), 1e-12);
    }
  }
}

}  // namespace
}  // namespace fgs
