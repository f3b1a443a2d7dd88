// BlockQr (square-root information by block QR) and its selected inverse
// (MarginalCovariances, CovarianceBlock) against dense linear algebra on random
// block-sparse problems shaped like a smoothing problem: a chain of states with
// tridiagonal coupling and a border of constant parameters coupled to many
// states.
//
// For min |r + J dx|^2 the Gauss-Newton step is dx = -(J^T J)^-1 J^T r and
// the selected inverse holds blocks of (J^T J)^-1.

#include "solver/core/block_qr.h"

#include <algorithm>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "Eigen/QR"
#include "gtest/gtest.h"

namespace fgs {
namespace {

using RowMajor =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// One group of rows r + sum_k J_k dx_{blocks[k]}.
struct Rows {
  std::vector<int> blocks;
  std::vector<RowMajor> jacobians;
  Eigen::VectorXd r;
};

struct TestProblem {
  std::vector<int> sizes;
  std::vector<Rows> rows;

  int Offset(int b) const {
    return std::accumulate(sizes.begin(), sizes.begin() + b, 0);
  }
  int Dim() const { return Offset(static_cast<int>(sizes.size())); }

  // The whole problem as one dense Jacobian and residual.
  void Dense(Eigen::MatrixXd* j, Eigen::VectorXd* r) const {
    int m = 0;
    for (const Rows& g : rows) m += static_cast<int>(g.r.size());
    j->setZero(m, Dim());
    r->resize(m);
    int row = 0;
    for (const Rows& g : rows) {
      const int gm = static_cast<int>(g.r.size());
      for (size_t k = 0; k < g.blocks.size(); ++k) {
        j->block(row, Offset(g.blocks[k]), gm, sizes[g.blocks[k]]) +=
            g.jacobians[k];
      }
      r->segment(row, gm) = g.r;
      row += gm;
    }
  }
};

Eigen::MatrixXd Gaussian(std::mt19937& rng, int rows, int cols) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::MatrixXd m(rows, cols);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) m(i, j) = n(rng);
  }
  return m;
}

void AddGroup(std::mt19937& rng, const std::vector<int>& blocks, int m,
              TestProblem* p) {
  Rows g;
  g.blocks = blocks;
  for (int b : blocks) g.jacobians.push_back(Gaussian(rng, m, p->sizes[b]));
  g.r = Gaussian(rng, m, 1);
  p->rows.push_back(std::move(g));
}

// A chain of `chain` blocks of size 4-5 coupled to their neighbours (a prior
// on the first, "motion" rows between consecutive ones, "measurement" rows on
// each), and `border` blocks of size 1-2, placed last, each seen by the
// measurement rows of about 60 % of the chain blocks. Rows and the blocks
// inside each row come in random order.
TestProblem MakeChainProblem(std::mt19937& rng, int chain, int border) {
  TestProblem p;
  std::uniform_int_distribution<int> chain_size(4, 5);
  std::uniform_int_distribution<int> border_size(1, 2);
  for (int k = 0; k < chain; ++k) p.sizes.push_back(chain_size(rng));
  for (int b = 0; b < border; ++b) p.sizes.push_back(border_size(rng));
  std::bernoulli_distribution coupled(0.6);
  AddGroup(rng, {0}, p.sizes[0], &p);
  for (int k = 1; k < chain; ++k) AddGroup(rng, {k - 1, k}, p.sizes[k], &p);
  for (int k = 0; k < chain; ++k) {
    std::vector<int> blocks = {k};
    for (int b = 0; b < border; ++b) {
      if (coupled(rng) || k == b) blocks.push_back(chain + b);
    }
    AddGroup(rng, blocks, 2, &p);
  }
  // Random order of the rows and of the blocks inside each row.
  std::shuffle(p.rows.begin(), p.rows.end(), rng);
  for (Rows& g : p.rows) {
    std::vector<int> order(g.blocks.size());
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    Rows shuffled;
    shuffled.r = g.r;
    for (int k : order) {
      shuffled.blocks.push_back(g.blocks[k]);
      shuffled.jacobians.push_back(g.jacobians[k]);
    }
    g = std::move(shuffled);
  }
  return p;
}

// What Factorize reports: success, or the block and component (0-based) it
// found undetermined.
struct FactorizeResult {
  bool ok = false;
  int block = -1;
  int component = -1;
};

FactorizeResult Factorize(BlockQr* qr, const double* damping = nullptr) {
  FactorizeResult f;
  f.ok = qr->Factorize(damping, &f.block, &f.component);
  return f;
}

BlockQr MakeQr(const TestProblem& p) {
  BlockQr qr(p.sizes);
  for (const Rows& g : p.rows) {
    std::vector<const double*> jac;
    for (const RowMajor& j : g.jacobians) jac.push_back(j.data());
    qr.AddRows(g.blocks, jac, g.r.data(), static_cast<int>(g.r.size()));
  }
  return qr;
}

// Each input group's r, in the factorisation's group order.
std::vector<Eigen::VectorXd> ResidualsByGroup(const BlockQr& qr) {
  std::vector<Eigen::VectorXd> w(qr.num_input_groups());
  std::vector<double> r, j_dx;
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(qr.dim());
  for (int g = 0; g < qr.num_input_groups(); ++g) {
    qr.InputRows(g, zero, &r, &j_dx);
    w[g] = Eigen::Map<const Eigen::VectorXd>(r.data(), r.size());
  }
  return w;
}

class BlockQrRandomChain : public ::testing::TestWithParam<int> {};

TEST_P(BlockQrRandomChain, StepEqualsDenseLeastSquares) {
  std::mt19937 rng(GetParam());
  const TestProblem p = MakeChainProblem(rng, 30, 2);
  BlockQr qr = MakeQr(p);
  ASSERT_EQ(qr.dim(), p.Dim());
  const FactorizeResult f = Factorize(&qr);
  ASSERT_TRUE(f.ok) << "block " << f.block << " component " << f.component;

  Eigen::MatrixXd j;
  Eigen::VectorXd r;
  p.Dense(&j, &r);
  const Eigen::MatrixXd h = j.transpose() * j;
  const Eigen::VectorXd expected = -h.llt().solve(j.transpose() * r);
  const Eigen::VectorXd step = qr.Step();
  ASSERT_EQ(step.size(), expected.size());
  const double scale = expected.cwiseAbs().maxCoeff();
  for (int i = 0; i < step.size(); ++i) {
    EXPECT_NEAR(step[i], expected[i], 1e-9 * scale) << "component " << i;
  }
  // The step zeroes the gradient of the dense problem.
  const Eigen::VectorXd gradient = j.transpose() * (r + j * step);
  EXPECT_LT(gradient.cwiseAbs().maxCoeff(),
            1e-9 * (j.transpose() * r).cwiseAbs().maxCoeff());
}

TEST_P(BlockQrRandomChain, SelectedInverseEqualsDenseInverse) {
  std::mt19937 rng(1000 + GetParam());
  const TestProblem p = MakeChainProblem(rng, 30, 2);
  BlockQr qr = MakeQr(p);
  const FactorizeResult f = Factorize(&qr);
  ASSERT_TRUE(f.ok) << "block " << f.block << " component " << f.component;

  Eigen::MatrixXd j;
  Eigen::VectorXd r;
  p.Dense(&j, &r);
  const Eigen::MatrixXd h = j.transpose() * j;
  const Eigen::MatrixXd sigma_dense =
      h.llt().solve(Eigen::MatrixXd::Identity(h.rows(), h.cols()));
  const Eigen::VectorXd sd = sigma_dense.diagonal().cwiseSqrt();

  std::vector<Eigen::MatrixXd> covs;
  qr.MarginalCovariances(&covs);
  const int n = static_cast<int>(p.sizes.size());
  ASSERT_EQ(static_cast<int>(covs.size()), n);
  const int chain = n - 2;
  // Every block of the selected inverse on R's pattern: Sigma_ji for j <= i
  // (size_j x size_i, column-major).
  int checked = 0;
  for (int row = 0; row < n; ++row) {
    ASSERT_NE(qr.CovarianceBlock(row, row), nullptr) << "no diagonal block";
    for (int col = row; col < n; ++col) {
      const double* data = qr.CovarianceBlock(row, col);
      if (data == nullptr) continue;
      const Eigen::Map<const Eigen::MatrixXd> block(data, p.sizes[row],
                                                    p.sizes[col]);
      const int oi = p.Offset(row), oj = p.Offset(col);
      for (int a = 0; a < block.rows(); ++a) {
        for (int b = 0; b < block.cols(); ++b) {
          // Relative to the scale of a covariance entry, sigma_i sigma_j.
          EXPECT_NEAR(block(a, b), sigma_dense(oi + a, oj + b),
                      1e-9 * sd[oi + a] * sd[oj + b])
              << "block (" << row << ", " << col << ") entry (" << a << ", "
              << b << ")";
        }
      }
      ++checked;
    }
  }
  // Below the diagonal, and outside the range, there is no block.
  EXPECT_EQ(qr.CovarianceBlock(1, 0), nullptr);
  // The marginal covariances are the diagonal blocks.
  for (int k = 0; k < n; ++k) {
    ASSERT_EQ(covs[k].rows(), p.sizes[k]);
    ASSERT_EQ(covs[k].cols(), p.sizes[k]);
    const int o = p.Offset(k);
    for (int a = 0; a < p.sizes[k]; ++a) {
      for (int b = 0; b < p.sizes[k]; ++b) {
        EXPECT_NEAR(covs[k](a, b), sigma_dense(o + a, o + b),
                    1e-9 * sd[o + a] * sd[o + b])
            << "block " << k << " entry (" << a << ", " << b << ")";
      }
    }
  }
  // The pattern holds at least the band and the border.
  for (int k = 0; k + 1 < chain; ++k) {
    EXPECT_NE(qr.CovarianceBlock(k, k + 1), nullptr) << k;
  }
  // Border block b is first seen at chain block b at the latest; from there
  // on elimination fills its coupling to every later chain block.
  for (int b = chain; b < n; ++b) {
    for (int k = b - chain; k < chain; ++k) {
      EXPECT_NE(qr.CovarianceBlock(k, b), nullptr) << b << " " << k;
    }
  }
  EXPECT_NE(qr.CovarianceBlock(n - 2, n - 1), nullptr);
  EXPECT_GE(checked, 2 * chain + 2 * chain + 1);
  // The diagonal blocks are symmetric.
  for (int k = 0; k < n; ++k) {
    const Eigen::MatrixXd& d = covs[k];
    EXPECT_LT((d - d.transpose()).cwiseAbs().maxCoeff(),
              1e-12 * d.cwiseAbs().maxCoeff());
  }
}

// Levenberg-Marquardt damping: Factorize(D) solves min |r + J dx|^2 +
// |D dx|^2, i.e. dx = -(J^T J + D^2)^-1 J^T r, and the same rows may be
// factorised again with another damping (or none).
TEST_P(BlockQrRandomChain, DampedStepEqualsDenseDampedLeastSquares) {
  std::mt19937 rng(2000 + GetParam());
  const TestProblem p = MakeChainProblem(rng, 30, 2);
  BlockQr qr = MakeQr(p);
  Eigen::MatrixXd j;
  Eigen::VectorXd r;
  p.Dense(&j, &r);
  const Eigen::MatrixXd h = j.transpose() * j;
  const Eigen::VectorXd g = j.transpose() * r;
  for (double lambda : {1e-3, 1.0, 100.0}) {
    const Eigen::VectorXd d = (lambda * h.diagonal()).cwiseSqrt();
    const FactorizeResult f = Factorize(&qr, d.data());
    ASSERT_TRUE(f.ok) << lambda;
    const Eigen::MatrixXd damped =
        h + Eigen::MatrixXd(d.cwiseAbs2().asDiagonal());
    const Eigen::VectorXd expected = -damped.llt().solve(g);
    const Eigen::VectorXd step = qr.Step();
    EXPECT_LT((step - expected).cwiseAbs().maxCoeff(),
              1e-9 * expected.cwiseAbs().maxCoeff())
        << lambda;
    // |z|^2 = twice the decrease of the damped model over the step.
    const double decrease = r.squaredNorm() - (r + j * step).squaredNorm() -
                            (d.cwiseProduct(step)).squaredNorm();
    EXPECT_NEAR(qr.SquaredZ(), decrease, 1e-9 * r.squaredNorm()) << lambda;
    // SolveNormalOfRows: (J^T J + D^2)^-1 J^T w, here with w = r (group by
    // group as the factorisation holds them), so J^T w = g.
    EXPECT_LT((qr.SolveNormalOfRows(ResidualsByGroup(qr)) + expected)
                  .cwiseAbs()
                  .maxCoeff(),
              1e-9 * expected.cwiseAbs().maxCoeff())
        << lambda;
  }
  // Undamped again: the Gauss-Newton step.
  ASSERT_TRUE(Factorize(&qr).ok);
  const Eigen::VectorXd expected = -h.llt().solve(g);
  EXPECT_LT((qr.Step() - expected).cwiseAbs().maxCoeff(),
            1e-9 * expected.cwiseAbs().maxCoeff());
  EXPECT_NEAR(qr.SquaredZ(), g.dot(h.llt().solve(g)), 1e-9 * r.squaredNorm());
}

INSTANTIATE_TEST_SUITE_P(Seeds, BlockQrRandomChain,
                         ::testing::Values(1, 2, 3, 4, 5));

// The step does not depend on the order the rows come in.
TEST(BlockQr, StepIndependentOfRowOrder) {
  std::mt19937 rng(77);
  TestProblem p = MakeChainProblem(rng, 30, 2);
  BlockQr a = MakeQr(p);
  ASSERT_TRUE(Factorize(&a).ok);
  std::reverse(p.rows.begin(), p.rows.end());
  BlockQr b = MakeQr(p);
  ASSERT_TRUE(Factorize(&b).ok);
  const Eigen::VectorXd sa = a.Step(), sb = b.Step();
  EXPECT_LT((sa - sb).cwiseAbs().maxCoeff(), 1e-10 * sa.cwiseAbs().maxCoeff());
}

// A chain where one component of block 7 never appears in any row.
TEST(BlockQr, ZeroColumnFailsNamingTheBlock) {
  std::mt19937 rng(11);
  TestProblem p = MakeChainProblem(rng, 30, 2);
  const int target = 7;
  for (Rows& g : p.rows) {
    for (size_t k = 0; k < g.blocks.size(); ++k) {
      if (g.blocks[k] == target) g.jacobians[k].col(2).setZero();
    }
  }
  BlockQr qr = MakeQr(p);
  const FactorizeResult f = Factorize(&qr);
  ASSERT_FALSE(f.ok);
  EXPECT_EQ(f.block, target);
  EXPECT_EQ(f.component, 2);
}

// A block that no row touches at all.
TEST(BlockQr, UntouchedBlockFailsNamingTheBlock) {
  std::mt19937 rng(12);
  TestProblem p = MakeChainProblem(rng, 10, 0);
  const int orphan = static_cast<int>(p.sizes.size());
  p.sizes.push_back(2);
  BlockQr qr = MakeQr(p);
  const FactorizeResult f = Factorize(&qr);
  ASSERT_FALSE(f.ok);
  EXPECT_EQ(f.block, orphan);
}

// Two border blocks that every row sees only as their sum b1 + b2: the sum is
// determined, each alone is not.
TEST(BlockQr, BlocksSeenOnlyAsTheirSumFail) {
  std::mt19937 rng(13);
  TestProblem p = MakeChainProblem(rng, 30, 0);
  const int b1 = 30, b2 = 31;
  p.sizes.push_back(1);
  p.sizes.push_back(1);
  std::normal_distribution<double> n(0.0, 1.0);
  for (Rows& g : p.rows) {
    if (g.blocks.size() != 1) continue;  // the measurement-like rows
    const Eigen::VectorXd c = Gaussian(rng, static_cast<int>(g.r.size()), 1);
    g.blocks.push_back(b1);
    g.jacobians.push_back(c);
    g.blocks.push_back(b2);
    g.jacobians.push_back(c);
  }
  BlockQr qr = MakeQr(p);
  const FactorizeResult f = Factorize(&qr);
  ASSERT_FALSE(f.ok) << "b1 and b2 only seen as b1 + b2";
  EXPECT_TRUE(f.block == b1 || f.block == b2) << f.block;
}

// Two components of one block seen only as their sum.
TEST(BlockQr, ComponentsSeenOnlyAsTheirSumFail) {
  std::mt19937 rng(14);
  TestProblem p = MakeChainProblem(rng, 30, 2);
  const int target = 12;
  for (Rows& g : p.rows) {
    for (size_t k = 0; k < g.blocks.size(); ++k) {
      if (g.blocks[k] == target) g.jacobians[k].col(1) = g.jacobians[k].col(0);
    }
  }
  BlockQr qr = MakeQr(p);
  const FactorizeResult f = Factorize(&qr);
  ASSERT_FALSE(f.ok);
  EXPECT_EQ(f.block, target);
}

// With the sum pinned by a prior on one of them, the same problem is fine.
TEST(BlockQr, BlocksSeenAsSumWithPriorSucceed) {
  std::mt19937 rng(13);
  TestProblem p = MakeChainProblem(rng, 30, 0);
  const int b1 = 30, b2 = 31;
  p.sizes.push_back(1);
  p.sizes.push_back(1);
  for (Rows& g : p.rows) {
    if (g.blocks.size() != 1) continue;
    const Eigen::VectorXd c = Gaussian(rng, static_cast<int>(g.r.size()), 1);
    g.blocks.push_back(b1);
    g.jacobians.push_back(c);
    g.blocks.push_back(b2);
    g.jacobians.push_back(c);
  }
  AddGroup(rng, {b2}, 1, &p);
  BlockQr qr = MakeQr(p);
  const FactorizeResult f = Factorize(&qr);
  ASSERT_TRUE(f.ok) << "block " << f.block << " component " << f.component;
  Eigen::MatrixXd j;
  Eigen::VectorXd r;
  p.Dense(&j, &r);
  const Eigen::VectorXd expected =
      -(j.transpose() * j).llt().solve(j.transpose() * r);
  const Eigen::VectorXd step = qr.Step();
  EXPECT_LT((step - expected).cwiseAbs().maxCoeff(),
            1e-9 * expected.cwiseAbs().maxCoeff());
}

// A fleet: `segments` chains (one log's states each) of `chain` blocks, and
// `border` shared blocks last that every chain's measurement rows see, with
// the rows in random order. The partition that goes with it.
TestProblem MakeFleetProblem(std::mt19937& rng, int segments, int chain,
                             int border, BlockPartition* partition) {
  TestProblem p;
  std::uniform_int_distribution<int> chain_size(4, 5);
  std::uniform_int_distribution<int> border_size(1, 2);
  partition->segment_begin.clear();
  for (int s = 0; s < segments; ++s) {
    partition->segment_begin.push_back(s * chain);
    for (int k = 0; k < chain; ++k) p.sizes.push_back(chain_size(rng));
  }
  partition->tail_begin = segments * chain;
  for (int b = 0; b < border; ++b) p.sizes.push_back(border_size(rng));
  std::bernoulli_distribution coupled(0.5);
  for (int s = 0; s < segments; ++s) {
    const int first = s * chain;
    AddGroup(rng, {first}, p.sizes[first], &p);
    for (int k = 1; k < chain; ++k) {
      AddGroup(rng, {first + k - 1, first + k}, p.sizes[first + k], &p);
    }
    for (int k = 0; k < chain; ++k) {
      std::vector<int> blocks = {first + k};
      for (int b = 0; b < border; ++b) {
        if (coupled(rng) || k == b) blocks.push_back(segments * chain + b);
      }
      AddGroup(rng, blocks, 2, &p);
    }
  }
  // A prior on one shared block: rows of the tail alone.
  AddGroup(rng, {segments * chain}, p.sizes[segments * chain], &p);
  std::shuffle(p.rows.begin(), p.rows.end(), rng);
  return p;
}

BlockQr MakeQr(const TestProblem& p, const BlockPartition& partition) {
  BlockQr qr(p.sizes, partition);
  for (const Rows& g : p.rows) {
    std::vector<const double*> jac;
    for (const RowMajor& j : g.jacobians) jac.push_back(j.data());
    qr.AddRows(g.blocks, jac, g.r.data(), static_cast<int>(g.r.size()));
  }
  return qr;
}

// Each segment eliminated on its own (on any number of threads), its
// reduced system then stacked under the tail's rows in segment order: the
// same stacks as one pass over the blocks, so the same factorisation, step
// and selected inverse, bit for bit.
TEST(BlockQrPartition, SameFactorisationBitForBitAtEveryThreadCount) {
  std::mt19937 rng(17);
  BlockPartition partition;
  const TestProblem p = MakeFleetProblem(rng, 5, 12, 3, &partition);
  Eigen::VectorXd damping(p.Dim());
  for (int i = 0; i < damping.size(); ++i) damping[i] = 0.1 + 0.01 * i;
  BlockQr reference = MakeQr(p);
  for (const double* d : {static_cast<const double*>(nullptr),
                          static_cast<const double*>(damping.data())}) {
    ASSERT_TRUE(Factorize(&reference, d).ok);
    const Eigen::VectorXd step = reference.Step();
    std::vector<Eigen::MatrixXd> covs;
    reference.MarginalCovariances(&covs);
    double z2_one_thread = 0.0;
    Eigen::VectorXd normal_one_thread;
    for (int threads : {1, 2, 3}) {
      SCOPED_TRACE("threads " + std::to_string(threads) +
                   (d != nullptr ? ", damped" : ""));
      partition.num_threads = threads;
      BlockQr qr = MakeQr(p, partition);
      ASSERT_EQ(qr.num_parts(), 6);
      EXPECT_EQ(qr.num_input_groups(), reference.num_input_groups());
      EXPECT_LT(
          (qr.ColumnNorms2() - reference.ColumnNorms2()).cwiseAbs().maxCoeff(),
          1e-13 * reference.ColumnNorms2().maxCoeff());
      ASSERT_TRUE(Factorize(&qr, d).ok);
      // |z|^2 is summed part by part (so that it is the same over MPI
      // ranks): the same bits at every thread count, and to rounding the
      // one pass's.
      if (threads == 1) z2_one_thread = qr.SquaredZ();
      EXPECT_EQ(qr.SquaredZ(), z2_one_thread);
      EXPECT_NEAR(qr.SquaredZ(), reference.SquaredZ(),
                  1e-14 * reference.SquaredZ());
      const Eigen::VectorXd s = qr.Step();
      for (int i = 0; i < s.size(); ++i) EXPECT_EQ(s[i], step[i]) << i;
      // (J^T J + D^2)^-1 J^T w, part by part: the same bits at every
      // thread count, and (with w = r) minus the step to rounding.
      const Eigen::VectorXd normal = qr.SolveNormalOfRows(ResidualsByGroup(qr));
      if (threads == 1) normal_one_thread = normal;
      for (int i = 0; i < normal.size(); ++i) {
        EXPECT_EQ(normal[i], normal_one_thread[i]) << i;
      }
      EXPECT_LT((normal + step).cwiseAbs().maxCoeff(),
                1e-9 * step.cwiseAbs().maxCoeff());
      std::vector<Eigen::MatrixXd> c;
      qr.MarginalCovariances(&c);
      ASSERT_EQ(c.size(), covs.size());
      const int n = static_cast<int>(p.sizes.size());
      for (int j = 0; j < n; ++j) {
        EXPECT_TRUE(c[j] == covs[j]) << "block " << j;
        for (int i = j; i < n; ++i) {
          const double* a = qr.CovarianceBlock(j, i);
          const double* b = reference.CovarianceBlock(j, i);
          ASSERT_EQ(a == nullptr, b == nullptr) << j << ", " << i;
          for (int e = 0; a != nullptr && e < p.sizes[j] * p.sizes[i]; ++e) {
            EXPECT_EQ(a[e], b[e]) << j << ", " << i;
          }
        }
      }
      // The tail's alone: the same bits, and nothing for the segments.
      std::vector<Eigen::MatrixXd> tail;
      qr.TailCovariances(&tail);
      ASSERT_EQ(tail.size(), covs.size());
      for (int j = 0; j < n; ++j) {
        if (j >= partition.tail_begin) {
          EXPECT_TRUE(tail[j] == covs[j]) << "block " << j;
        } else {
          EXPECT_EQ(tail[j].size(), 0) << "block " << j;
        }
      }
      // The tail's rows of R are the sum of the segments' reduced systems
      // with the tail's own rows: its covariance is the dense inverse's.
      Eigen::MatrixXd jd;
      Eigen::VectorXd rd;
      p.Dense(&jd, &rd);
      Eigen::MatrixXd h = jd.transpose() * jd;
      if (d != nullptr) h += damping.cwiseAbs2().asDiagonal();
      const Eigen::MatrixXd sigma =
          h.llt().solve(Eigen::MatrixXd::Identity(h.rows(), h.cols()));
      const int last = n - 1;
      const int o = p.Offset(last);
      EXPECT_LT((c[last] - sigma.block(o, o, p.sizes[last], p.sizes[last]))
                    .cwiseAbs()
                    .maxCoeff(),
                1e-10 * sigma.diagonal().maxCoeff());
    }
  }
}

// The first undetermined block in block order, whichever segment's thread
// finds it first: a block of the third segment that no row touches, and a
// tail block without rows.
TEST(BlockQrPartition, NamesTheFirstUndeterminedBlockAsOnePassWould) {
  for (bool in_tail : {false, true}) {
    std::mt19937 rng(23);
    BlockPartition partition;
    TestProblem p = MakeFleetProblem(rng, 4, 6, 2, &partition);
    const int victim = in_tail ? partition.tail_begin + 1 : 2 * 6 + 3;
    // Drop the victim's columns from every row: its column is then empty.
    for (Rows& g : p.rows) {
      for (size_t k = 0; k < g.blocks.size(); ++k) {
        if (g.blocks[k] == victim) g.jacobians[k].setZero();
      }
    }
    BlockQr reference = MakeQr(p);
    const FactorizeResult expected = Factorize(&reference);
    ASSERT_FALSE(expected.ok);
    EXPECT_EQ(expected.block, victim);
    for (int threads : {1, 2, 4}) {
      partition.num_threads = threads;
      BlockQr qr = MakeQr(p, partition);
      const FactorizeResult f = Factorize(&qr);
      EXPECT_FALSE(f.ok);
      EXPECT_EQ(f.block, expected.block) << threads << " threads";
      EXPECT_EQ(f.component, expected.component);
    }
  }
}

}  // namespace
}  // namespace fgs
