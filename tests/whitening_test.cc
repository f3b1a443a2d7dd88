// SqrtInformation: the upper-triangular L with L^T L = R^-1 that whitens
// every factor, and the SPD check that guards it.

#include "factors/whitening.h"

#include <cmath>
#include <limits>
#include <random>

#include "Eigen/Core"
#include "Eigen/LU"
#include "gtest/gtest.h"

namespace fgs {
namespace {

// A random SPD matrix with standard deviations spread over two decades and
// correlations up to about 0.9.
Eigen::MatrixXd RandomSpd(std::mt19937& rng, int n) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> log_sd(-1.0, 1.0);
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) a(i, j) = g(rng);
  }
  Eigen::MatrixXd c = a * a.transpose() + 0.2 * Eigen::MatrixXd::Identity(n, n);
  Eigen::VectorXd s(n);
  for (int i = 0; i < n; ++i) {
    s[i] = std::pow(10.0, log_sd(rng)) / std::sqrt(c(i, i));
  }
  return s.asDiagonal() * c * s.asDiagonal();
}

void ExpectWhitens(const Eigen::MatrixXd& r, const Eigen::MatrixXd& l,
                   double tol) {
  const int n = static_cast<int>(r.rows());
  ASSERT_EQ(l.rows(), n);
  ASSERT_EQ(l.cols(), n);
  for (int i = 0; i < n; ++i) {
    EXPECT_GT(l(i, i), 0.0);
    for (int j = 0; j < i; ++j) EXPECT_EQ(l(i, j), 0.0) << "not upper";
  }
  // L^T L = R^-1  <=>  L R L^T = I  (the whitened noise has unit covariance).
  const Eigen::MatrixXd white = l * r * l.transpose();
  EXPECT_LT((white - Eigen::MatrixXd::Identity(n, n)).cwiseAbs().maxCoeff(),
            tol)
      << white;
}

TEST(SqrtInformation, WhitensRandomSpdMatrices) {
  std::mt19937 rng(1);
  for (int n : {1, 2, 3, 5}) {
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::MatrixXd r = RandomSpd(rng, n);
      ASSERT_TRUE(IsSymmetricPositiveDefinite(r)) << r;
      Eigen::MatrixXd l;
      ASSERT_TRUE(SqrtInformation(r, &l)) << r;
      ExpectWhitens(r, l, 1e-9);
      // And L^T L is R^-1 itself.
      const Eigen::MatrixXd inverse = r.inverse();
      EXPECT_LT((l.transpose() * l - inverse).cwiseAbs().maxCoeff(),
                1e-9 * inverse.cwiseAbs().maxCoeff());
    }
  }
}

TEST(SqrtInformation, DiagonalGivesInverseStandardDeviations) {
  Eigen::MatrixXd r = Eigen::Vector3d(0.25, 4.0, 1e-6).asDiagonal();
  Eigen::MatrixXd l;
  ASSERT_TRUE(SqrtInformation(r, &l));
  const Eigen::MatrixXd expected = Eigen::Vector3d(2.0, 0.5, 1e3).asDiagonal();
  EXPECT_LT((l - expected).cwiseAbs().maxCoeff(), 1e-10);
}

// Units may differ by many orders of magnitude between components; that is
// not singularity.
TEST(SqrtInformation, AcceptsBadlyScaledButWellConditionedMatrices) {
  Eigen::MatrixXd r(2, 2);
  r << 1e-10, 0.5e-2, 0.5e-2, 1e6;  // correlation 0.5
  Eigen::MatrixXd l;
  ASSERT_TRUE(SqrtInformation(r, &l));
  ExpectWhitens(r, l, 1e-9);
  r << 1e-30, 0.0, 0.0, 1.0;
  ASSERT_TRUE(SqrtInformation(r, &l)) << "std 1e-15 and 1";
  ExpectWhitens(r, l, 1e-9);
  // A prior that pins the start position (std 1e-10 m) but not the velocity
  // (std 100 m/s).
  const Eigen::MatrixXd pinned =
      Eigen::Vector4d(1e-20, 1e-20, 1e4, 1e4).asDiagonal();
  ASSERT_TRUE(SqrtInformation(pinned, &l));
  ExpectWhitens(pinned, l, 1e-9);
}

// A matrix symmetric up to rounding (as written and read back by a YAML
// file) is accepted and treated as its symmetric part.
TEST(SqrtInformation, AcceptsRoundingAsymmetry) {
  Eigen::MatrixXd r(2, 2);
  r << 2.0, 0.3, 0.3 * (1 + 1e-14), 1.0;
  Eigen::MatrixXd l;
  ASSERT_TRUE(SqrtInformation(r, &l));
  ExpectWhitens(0.5 * (r + r.transpose()), l, 1e-12);
}

TEST(SqrtInformation, RejectsNonSymmetric) {
  Eigen::MatrixXd r(2, 2);
  r << 1.0, 0.5, 0.0, 1.0;
  Eigen::MatrixXd l;
  EXPECT_FALSE(SqrtInformation(r, &l));
  EXPECT_FALSE(IsSymmetricPositiveDefinite(r));
}

TEST(SqrtInformation, RejectsIndefinite) {
  Eigen::MatrixXd l;
  Eigen::MatrixXd r(2, 2);
  r << 1.0, 2.0, 2.0, 1.0;
  EXPECT_FALSE(SqrtInformation(r, &l));
  r << -1.0, 0.0, 0.0, 1.0;
  EXPECT_FALSE(SqrtInformation(r, &l));
  Eigen::MatrixXd r3(3, 3);
  r3 << 2, -1, 0, -1, 2, -1, 0, -1, -0.5;
  EXPECT_FALSE(SqrtInformation(r3, &l));
}

TEST(SqrtInformation, RejectsSingular) {
  Eigen::MatrixXd l;
  EXPECT_FALSE(SqrtInformation(Eigen::MatrixXd::Zero(2, 2), &l));
  Eigen::MatrixXd r(2, 2);
  r << 4.0, 2.0, 2.0, 1.0;
  EXPECT_FALSE(SqrtInformation(r, &l));
  Eigen::MatrixXd r3(3, 3);
  r3 << 1, 2, 3, 2, 4, 6, 3, 6, 10;  // rank 2
  EXPECT_FALSE(SqrtInformation(r3, &l));
  Eigen::MatrixXd r1(1, 1);
  r1 << 0.0;
  EXPECT_FALSE(SqrtInformation(r1, &l));
}

// A rank-one matrix written in decimals, v v^T with v = (1, 1/3): rounding
// leaves it positive definite by about 1e-17, with a condition number of
// 1e17; whitening by it would be meaningless.
TEST(SqrtInformation, RejectsSingularUpToRounding) {
  Eigen::MatrixXd l;
  Eigen::MatrixXd r(2, 2);
  const double third = 1.0 / 3.0;
  r << 1.0, third, third, 1.0 / 9.0;
  EXPECT_FALSE(SqrtInformation(r, &l)) << "rank one up to rounding";
  Eigen::MatrixXd r3(3, 3);
  r3 << 0.09, 0.03, 0.06, 0.03, 0.01, 0.02, 0.06, 0.02, 0.04;  // (.3 .1 .2)^2
  EXPECT_FALSE(SqrtInformation(r3, &l)) << "rank one up to rounding";
  // Correlation 1 - 1e-15: positive definite as written, but with a
  // condition number of 1e15 nothing whitened by it means anything.
  r << 1.0, 0.999999999999999, 0.999999999999999, 1.0;
  EXPECT_FALSE(SqrtInformation(r, &l)) << "correlation 1 - 1e-15";
  // Strongly but genuinely correlated is fine.
  r << 1.0, 0.999999, 0.999999, 1.0;
  ASSERT_TRUE(SqrtInformation(r, &l)) << "correlation 1 - 1e-6";
  ExpectWhitens(r, l, 1e-6);
}

TEST(SqrtInformation, RejectsNonFinite) {
  Eigen::MatrixXd l;
  Eigen::MatrixXd r = Eigen::MatrixXd::Identity(2, 2);
  r(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(SqrtInformation(r, &l));
  r = Eigen::MatrixXd::Identity(2, 2);
  r(0, 1) = r(1, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(SqrtInformation(r, &l));
  r = Eigen::MatrixXd::Identity(2, 2);
  r(1, 1) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(SqrtInformation(r, &l));
}

TEST(SqrtInformation, RejectsBadShapes) {
  Eigen::MatrixXd l;
  EXPECT_FALSE(SqrtInformation(Eigen::MatrixXd::Identity(2, 3), &l));
  EXPECT_FALSE(SqrtInformation(Eigen::MatrixXd(0, 0), &l));
}

}  // namespace
}  // namespace fgs
