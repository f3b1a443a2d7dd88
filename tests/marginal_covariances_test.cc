// BlockQr::MarginalCovariances (the selected inverse read straight off the
// square-root factor R) and the off-diagonal blocks it leaves on R's pattern
// (CovarianceBlock) against the dense inverse of J^T J, on random problems
// shaped like smoothing problems: a chain of states with tridiagonal coupling,
// a random-walk bias block beside some states, and a border of constant
// parameters coupled to many states.

#include <random>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "gtest/gtest.h"
#include "solver/core/block_qr.h"

namespace fgs {
namespace {

using RowMajor =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct Problem {
  std::vector<int> sizes;
  std::vector<int> offsets;
  Eigen::MatrixXd jacobian;  // dense, for the reference
  BlockQr qr{{}};
};

// Adds m random rows over `blocks` to both the BlockQr and the dense J.
void AddRandomRows(std::mt19937* rng, const std::vector<int>& blocks, int m,
                   Problem* p) {
  std::normal_distribution<double> normal;
  std::vector<RowMajor> jacobians;
  std::vector<const double*> pointers;
  const Eigen::Index row = p->jacobian.rows();
  p->jacobian.conservativeResize(row + m, Eigen::NoChange);
  p->jacobian.bottomRows(m).setZero();
  for (int b : blocks) {
    RowMajor j(m, p->sizes[b]);
    for (int r = 0; r < j.rows(); ++r) {
      for (int c = 0; c < j.cols(); ++c) j(r, c) = normal(*rng);
    }
    p->jacobian.block(row, p->offsets[b], m, p->sizes[b]) += j;
    jacobians.push_back(std::move(j));
  }
  for (const RowMajor& j : jacobians) pointers.push_back(j.data());
  Eigen::VectorXd r(m);
  for (int i = 0; i < m; ++i) r[i] = normal(*rng);
  p->qr.AddRows(blocks, pointers, r.data(), m);
}

// num_states chain states of size 4 (each followed by a size-1 random-walk
// block every third state) and num_border constant blocks of size 2.
Problem MakeProblem(unsigned seed, int num_states, int num_border) {
  std::mt19937 rng(seed);
  Problem p;
  std::vector<int> state_block, walk_block;
  for (int k = 0; k < num_states; ++k) {
    state_block.push_back(static_cast<int>(p.sizes.size()));
    p.sizes.push_back(4);
    if (k % 3 == 0) {
      walk_block.push_back(static_cast<int>(p.sizes.size()));
      p.sizes.push_back(1);
    }
  }
  std::vector<int> border;
  for (int i = 0; i < num_border; ++i) {
    border.push_back(static_cast<int>(p.sizes.size()));
    p.sizes.push_back(2);
  }
  p.offsets.assign(p.sizes.size() + 1, 0);
  for (size_t i = 0; i < p.sizes.size(); ++i) {
    p.offsets[i + 1] = p.offsets[i] + p.sizes[i];
  }
  p.jacobian.resize(0, p.offsets.back());
  p.qr = BlockQr(p.sizes);
  AddRandomRows(&rng, {state_block[0]}, 4, &p);  // a prior
  for (int k = 0; k + 1 < num_states; ++k) {
    AddRandomRows(&rng, {state_block[k + 1], state_block[k]}, 4, &p);
  }
  for (int k = 0; k < num_states; ++k) {
    std::vector<int> blocks = {state_block[k]};
    if (k % 3 == 0) blocks.push_back(walk_block[k / 3]);
    if (!border.empty() && k % 2 == 0) blocks.push_back(border[k % num_border]);
    AddRandomRows(&rng, blocks, 2, &p);
  }
  for (size_t w = 0; w + 1 < walk_block.size(); ++w) {
    AddRandomRows(&rng, {walk_block[w], walk_block[w + 1]}, 1, &p);
  }
  for (int b : border) AddRandomRows(&rng, {b}, 2, &p);
  return p;
}

class MarginalCovariances : public ::testing::TestWithParam<unsigned> {};

TEST_P(MarginalCovariances, EqualDenseInverseOnTheFactorsPattern) {
  Problem p = MakeProblem(GetParam(), 30 + GetParam() % 7, GetParam() % 3);
  ASSERT_TRUE(p.qr.Factorize());
  std::vector<Eigen::MatrixXd> covs;
  p.qr.MarginalCovariances(&covs);
  ASSERT_EQ(covs.size(), p.sizes.size());
  const Eigen::MatrixXd h = p.jacobian.transpose() * p.jacobian;
  const Eigen::MatrixXd dense =
      h.ldlt().solve(Eigen::MatrixXd::Identity(h.rows(), h.cols()));
  const int n = static_cast<int>(p.sizes.size());
  for (int j = 0; j < n; ++j) {
    const int o = p.offsets[j], s = p.sizes[j];
    const Eigen::MatrixXd expected = dense.block(o, o, s, s);
    const double scale = 1.0 + expected.cwiseAbs().maxCoeff();
    EXPECT_LT((covs[j] - expected).cwiseAbs().maxCoeff(), 1e-9 * scale)
        << "block " << j;
    const double* selected = p.qr.CovarianceBlock(j, j);
    ASSERT_NE(selected, nullptr);
    EXPECT_LT((covs[j] - Eigen::Map<const Eigen::MatrixXd>(selected, s, s))
                  .cwiseAbs()
                  .maxCoeff(),
              1e-12 * scale)
        << "block " << j;
    EXPECT_EQ(covs[j], covs[j].transpose()) << "block " << j;
  }
  // The off-diagonal blocks of the selected inverse: every one on R's
  // pattern, among them the band of the chain (consecutive states share a
  // motion row).
  int off_diagonal = 0;
  for (int j = 0; j < n; ++j) {
    for (int i = j + 1; i < n; ++i) {
      const double* block = p.qr.CovarianceBlock(j, i);
      if (block == nullptr) continue;
      ++off_diagonal;
      const Eigen::Map<const Eigen::MatrixXd> sigma(block, p.sizes[j],
                                                    p.sizes[i]);
      const Eigen::MatrixXd expected =
          dense.block(p.offsets[j], p.offsets[i], p.sizes[j], p.sizes[i]);
      const double scale = 1.0 + expected.cwiseAbs().maxCoeff();
      EXPECT_LT((sigma - expected).cwiseAbs().maxCoeff(), 1e-9 * scale)
          << "block (" << j << ", " << i << ")";
    }
  }
  EXPECT_GE(off_diagonal, 30 - 1);
}

INSTANTIATE_TEST_SUITE_P(Seeds, MarginalCovariances,
                         ::testing::Values(1u, 2u, 3u, 4u, 5u, 6u));

}  // namespace
}  // namespace fgs
