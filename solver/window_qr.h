// The square-root information form of a sliding window's linearised
// problem, with the three things a fixed-lag smoother needs from it: the
// Gauss-Newton step, the marginal covariance of single blocks, and the rows
// that eliminating the leading blocks carries to the rest (the linear prior
// that marginalisation leaves behind).
//
//   min |r + J dx|^2,   Q^T [J r] = [R z; 0 e],   H = J^T J = R^T R.
//
// As in solver/block_qr.h, block j is eliminated by stacking every row group
// whose first block is j, with the columns of every block those rows touch,
// and reducing the stack by Householder reflections. The first size_j rows
// are block row j of R (and z_j); the rest, free of block j, go on as a row
// group to the next block they touch. In time order the window's Jacobian is
// block-banded, so this is linear in the number of states. Unlike BlockQr,
// the buffers are kept from one factorisation to the next: a window is
// factorised every step, and allocation would cost more than the arithmetic.
//
// Marginalisation. When the leading blocks M = {0..k-1} are eliminated first,
// the row groups they leave behind, [J_S | r_S] over the remaining blocks S,
// satisfy, for every dx_S,
//   min_{dx_M} |r + J_M dx_M + J_S dx_S|^2 = |r_S + J_S dx_S|^2 + |e_M|^2
// (Q is orthogonal, and block rows 0..k-1 of R can always be solved for
// dx_M): they are the Schur complement of M in square-root form, a linear
// prior on S that keeps all and only the information the rows held.
//
// Marginal covariances. Sigma = H^-1 = R^-1 R^-T, so the diagonal block of
// block j is W^T W with W = R^-T E_j (E_j: the identity's columns of block
// j), found by forward substitution from block j on: only the blocks after j
// enter, so the newest state's covariance (near the end of the order) costs
// O(1) and the oldest one's O(window).

#ifndef FGS_SOLVER_WINDOW_QR_H_
#define FGS_SOLVER_WINDOW_QR_H_

#include <vector>

#include "Eigen/Core"

namespace fgs {

class WindowQr {
 public:
  // Starts a new problem over blocks of these sizes, eliminated in this
  // order. If num_marginalized > 0, Factorize keeps the rows that blocks
  // 0..num_marginalized-1 carry to the others (see CarriedRows).
  void Reset(const std::vector<int>& block_sizes, int num_marginalized = 0);

  int num_blocks() const { return static_cast<int>(sizes_.size()); }
  int dim() const { return offsets_.empty() ? 0 : offsets_.back(); }
  int offset(int i) const { return offsets_[i]; }
  int block_size(int i) const { return sizes_[i]; }

  // Adds m rows r + sum_k J_k dx_{blocks[k]}, J_k row-major m x
  // size(blocks[k]). The blocks may come in any order, each at most once.
  void AddRows(int num_blocks, const int* blocks,
               const double* const* jacobians, const double* r, int m);

  // Factorises. Returns false if block *bad_block is not determined by the
  // rows (a diagonal of R below 1e-9 of its column's norm); *bad_component
  // is the first such component.
  bool Factorize(int* bad_block, int* bad_component);

  // After Factorize: the Gauss-Newton step dx = -R^-1 z (dim() values).
  void Step(Eigen::VectorXd* dx) const;
  // |z|^2 / 2: how much the step lowers the linearised cost.
  double PredictedDecrease() const { return predicted_decrease_; }
  // The marginal covariance of one block.
  Eigen::MatrixXd MarginalCovariance(int block) const;
  // The rows [J | r] over *blocks (ascending) that eliminating the first
  // num_marginalized blocks left for the others, compressed to at most as
  // many rows as columns. False if there are none.
  bool CarriedRows(std::vector<int>* blocks, Eigen::MatrixXd* J,
                   Eigen::VectorXd* r) const;

 private:
  // Rows over some blocks: column-major [J r], J's columns the blocks in
  // ascending order.
  struct Group {
    std::vector<int> blocks;
    std::vector<int> col;  // column offset of each block, then the width
    int rows = 0;
    std::vector<double> a;  // rows x (width + 1), column-major
    bool carried = false;   // made by eliminating a block
    int width() const { return col.back(); }
  };
  Group* NewGroup();
  void CopyGroup(const Group& from, Group* to) const;

  std::vector<int> sizes_;
  std::vector<int> offsets_;
  int num_marginalized_ = 0;

  std::vector<Group> pool_;  // every group made since Reset
  int num_groups_ = 0;
  std::vector<std::vector<int>> pending_;  // group indices, by first block

  // Block row j of R: the first size_j rows of block j's reduced stack,
  // over its columns (rows[j].blocks; the first is j) and z_j.
  std::vector<Group> r_rows_;
  std::vector<Group> carried_;  // the snapshot for CarriedRows
  int num_carried_ = 0;
  double predicted_decrease_ = 0.0;

  // Scratch.
  std::vector<int> cols_;
  std::vector<int> col_offset_;
  std::vector<double> stack_;
  std::vector<double> norms_;
  mutable std::vector<double> solve_;
};

// Householder QR in place of the column-major rows x cols matrix a (leading
// dimension rows): on return its upper triangle holds R and the lower part
// zeros. Columns after `reduce` (the right-hand side) are transformed but
// not reduced.
void HouseholderInPlace(double* a, int rows, int cols, int reduce);

}  // namespace fgs

#endif  // FGS_SOLVER_WINDOW_QR_H_
