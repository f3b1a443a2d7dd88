// A symmetric block-sparse matrix, and the selected inverse of a matrix given
// by its block LDL^T factors.
//
// A smoothing problem ordered in time is block-tridiagonal (plus a border for
// constant parameters). Eliminating the blocks in that order creates fill only
// inside the band and the border, so factorisation, solves and the selected
// inverse (every block of the inverse that lies in the factor's pattern, the
// diagonal blocks among them) all take time linear in the number of states.
//
// Selected inverse (Takahashi's equations, j descending), with N(j) the rows
// i > j of column j:
//   Sigma_ij = - sum_{k in N(j)} Sigma_ik L_kj            (i in N(j))
//   Sigma_jj = D_j^-1 - sum_{k in N(j)} L_kj^T Sigma_kj
// Sigma_ik for i, k in N(j) is always in the pattern (N(j) is a clique of
// the filled graph), so only pattern blocks are ever read.

#ifndef FGS_SOLVER_BLOCK_MATRIX_H_
#define FGS_SOLVER_BLOCK_MATRIX_H_

#include <string>
#include <utility>
#include <vector>

#include "Eigen/Core"

namespace fgs {

class BlockSymmetricMatrix {
 public:
  explicit BlockSymmetricMatrix(std::vector<int> block_sizes);

  int num_blocks() const { return static_cast<int>(sizes_.size()); }
  int block_size(int i) const { return sizes_[i]; }
  int offset(int i) const { return offsets_[i]; }
  int dim() const { return offsets_.back(); }

  // The block (i, j), i >= j, created as zero if absent.
  Eigen::MatrixXd& At(int i, int j);
  // The block (i, j), i >= j, or nullptr.
  const Eigen::MatrixXd* Find(int i, int j) const;

  // The column j's blocks (row i >= j, block), rows ascending; the diagonal
  // block first.
  using Column = std::vector<std::pair<int, Eigen::MatrixXd>>;
  const Column& column(int j) const { return columns_[j]; }
  Column& column(int j) { return columns_[j]; }

  // The matrix as a dense one (tests and small problems).
  Eigen::MatrixXd ToDense() const;

 private:
  std::vector<int> sizes_;
  std::vector<int> offsets_;
  std::vector<Column> columns_;
};

// H = L D L^T with L unit block lower triangular: the form the selected
// inverse reads. Made by BlockQr::ToLdlt.
class BlockLdlt {
 public:
  // factor's column j holds (j, D_j^-1), then (i, L_ij) for i > j.
  static BlockLdlt FromFactor(BlockSymmetricMatrix factor);

  // The inverse's blocks on the factor's pattern; block (j, j) is the
  // marginal covariance of block j.
  BlockSymmetricMatrix SelectedInverse() const;

 private:
  BlockSymmetricMatrix factor_{{}};
};

}  // namespace fgs

#endif  // FGS_SOLVER_BLOCK_MATRIX_H_
