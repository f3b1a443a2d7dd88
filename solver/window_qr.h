// The square-root information form of a sliding window's linearised
// problem, with the things a fixed-lag smoother needs from it: the
// Gauss-Newton step, the marginal covariance of single blocks, the rows that
// eliminating the leading blocks carries to the rest (the linear prior that
// marginalisation leaves behind), and reuse of the previous step's work.
//
//   min |r + J dx|^2,   Q^T [J r] = [R z; 0 e],   H = J^T J = R^T R.
//
// As in solver/block_qr.h, block j is eliminated by stacking every row group
// whose first block is j, with the columns of every block those rows touch,
// and reducing the stack by Householder reflections. The first size_j rows
// are block row j of R (and z_j); the rest, free of block j, go on as a row
// group to the next block they touch. In time order the window's Jacobian is
// block-banded, so this is linear in the number of states.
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
// O(1) and the oldest one's O(window). The joint covariance of several
// blocks is the same with the columns of all of them (each column's
// substitution starting at its block), W^T W over all the columns.
//
// Reuse. Eliminating block j reads only the rows whose first block is j and
// the row groups earlier eliminations carried to it. If the blocks 0..k-1 of
// a new factorisation are the previous one's (after the blocks marginalised
// since, which came first), in the same order, and no row group whose first
// block is among them has changed, their eliminations are exactly the
// previous ones: Begin() keeps them, and only the rows of factors whose
// first block is at k or later need adding. In a window that moves by one
// state per step, with rows linearised once and relinearised only when their
// linearisation has become inaccurate, that leaves the newest few blocks.

#ifndef FGS_SOLVER_WINDOW_QR_H_
#define FGS_SOLVER_WINDOW_QR_H_

#include <cstdint>
#include <deque>
#include <vector>

#include "Eigen/Core"

namespace fgs {

class WindowQr {
 public:
  // Starts a factorisation over the blocks `keys` (unique identities, in
  // elimination order) of these sizes. The eliminations of the previous
  // factorisation's blocks, after its first `dropped` ones, are kept as far
  // as the two orders agree and before position `first_dirty` (the first
  // block a changed row group starts at). Returns how many were kept, k: add
  // the rows of every factor whose first block is at k or later, and only
  // those. If num_marginalized > 0, the rows that blocks 0..num_marginalized-1
  // carry to the others are kept for CarriedRows.
  int Begin(const std::vector<uint64_t>& keys, const std::vector<int>& sizes,
            int dropped, int first_dirty, int num_marginalized);

  int num_blocks() const { return static_cast<int>(sizes_.size()); }
  int dim() const { return offsets_.empty() ? 0 : offsets_.back(); }
  int offset(int i) const { return offsets_[i]; }
  int block_size(int i) const { return sizes_[i]; }

  // Adds m rows r + sum_k J_k dx_{blocks[k]}, J_k row-major m x
  // size(blocks[k]). The blocks may come in any order, each at most once.
  void AddRows(int num_blocks, const int* blocks,
               const double* const* jacobians, const double* r, int m);

  // Factorises (from the first block not kept). Returns false if block
  // *bad_block is not determined by the rows (a diagonal of R below 1e-9 of
  // its column's norm); *bad_component is the first such component.
  bool Factorize(int* bad_block, int* bad_component);

  // After Factorize: the Gauss-Newton step dx = -R^-1 z (dim() values).
  void Step(Eigen::VectorXd* dx) const;
  // |z|^2 / 2: how much the step lowers the linearised cost.
  double PredictedDecrease() const;
  // The marginal covariance of one block.
  Eigen::MatrixXd MarginalCovariance(int block) const;
  // The joint marginal covariance of several blocks, in the order given (a
  // block may appear more than once: its rows and columns repeat). Costs
  // O(dimension after the earliest of them) per column.
  Eigen::MatrixXd JointMarginalCovariance(const std::vector<int>& blocks) const;
  // The rows [J | r] over *blocks (ascending) that eliminating the first
  // num_marginalized blocks left for the others, compressed to at most as
  // many rows as columns when they came in more than one group (then
  // *exact_copy is false: they are not the groups the later eliminations
  // read). False if there are none.
  bool CarriedRows(std::vector<int>* blocks, Eigen::MatrixXd* J,
                   Eigen::VectorXd* r, bool* exact_copy) const;

 private:
  // Rows over some blocks: column-major [J r], J's columns the blocks in
  // ascending order.
  struct Group {
    std::vector<int> blocks;
    std::vector<int> col;  // column offset of each block, then the width
    int rows = 0;
    std::vector<double> a;  // rows x (width + 1), column-major
    int width() const { return col.back(); }
  };
  // Block j's elimination: block row j of R (its first block is j) with
  // z_j in the last column, and the group it carried on (rows == 0: none).
  struct Elimination {
    Group r_row;
    Group carried;
    double decrease = 0.0;  // |z_j|^2 / 2
  };
  Group* NewGroup();
  // JointMarginalCovariance's W = R^-T E over the rows from block `first`
  // on, t (row-major, cols wide) holding E on entry; kCols > 0: cols is
  // kCols, fixed at compile time.
  template <int kCols>
  void SolveTransposed(int first, int cols, double* t) const;

  std::vector<uint64_t> keys_;
  std::vector<int> sizes_;
  std::vector<int> offsets_;
  int num_marginalized_ = 0;
  int start_ = 0;       // the first elimination not kept
  bool valid_ = false;  // the eliminations describe keys_

  std::deque<Group> pool_;  // the rows added since Begin
  int num_groups_ = 0;
  std::vector<std::vector<const Group*>> pending_;  // by first block
  std::vector<Elimination> elim_;

  // Scratch.
  std::vector<uint64_t> old_keys_;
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
