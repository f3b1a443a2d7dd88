// The square-root information form of a least-squares problem over parameter
// blocks: a block QR factorisation of the whitened Jacobian, eliminated block
// by block in the given order,
//
//   min |r + J dx|^2,   Q^T [J r] = [R z; 0 e],   H = J^T J = R^T R.
//
// Forming H = J^T J squares the condition number: states a millisecond apart
// give information entries of order q^-1 dt^-3 and the Schur complements of
// H then lose most of their digits to cancellation. The QR route works on J
// itself and keeps them, which is what lets a smoother agree with a Kalman/RTS
// reference to 1e-8 on logs with irregular, close-spaced times.
//
// Eliminating block j: every row group whose first block is j is stacked,
// with the columns of every block those rows touch, and reduced by a dense
// Householder QR. The first size_j rows are block row j of R (with z_j); the
// rest, free of block j, go on as a row group to the next block they touch.
// In time order this is linear in the number of states.

#ifndef FGS_SOLVER_BLOCK_QR_H_
#define FGS_SOLVER_BLOCK_QR_H_

#include <string>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "problems/status.h"
#include "solver/block_matrix.h"

namespace fgs {

class BlockQr {
 public:
  explicit BlockQr(std::vector<int> block_sizes);

  int num_blocks() const { return static_cast<int>(sizes_.size()); }
  int dim() const { return offsets_.back(); }
  int offset(int i) const { return offsets_[i]; }
  int block_size(int i) const { return sizes_[i]; }

  // Makes room for num_groups AddRows calls totalling about num_doubles
  // values (m x (width + 1) each), and for what factorising carries on, so
  // that the buffers are not regrown and copied (an optional hint).
  void Reserve(size_t num_groups, size_t num_doubles);

  // Empties the rows and the factorisation, keeping every buffer's capacity,
  // for another linearisation over the same blocks (no fresh memory, and so
  // no page faults, on the second and later passes).
  void Clear();

  // Adds m rows r + sum_k J_k dx_{blocks[k]}; jacobians[k] is m x
  // size(blocks[k]), row-major. Blocks may come in any order.
  void AddRows(const std::vector<int>& blocks,
               const std::vector<const double*>& jacobians, const double* r,
               int m);

  // Factorises. Fails, naming the block by labels[j] and its least
  // determined component, when block j is not determined by the rows (a
  // diagonal of R_jj below 1e-9 of its column's norm).
  Status Factorize(const std::vector<std::string>& labels);

  // The Gauss-Newton step dx = -R^-1 z.
  Eigen::VectorXd Step() const;

  // H = R^T R as the block LDL^T that gives the selected inverse.
  BlockLdlt ToLdlt() const;

  // The marginal covariance of every block: the diagonal blocks of
  // (R^T R)^-1, by the selected inverse on R's pattern, j descending, with
  // N(j) the blocks i > j of R's block row j:
  //   Sigma_ji = -R_jj^-1 sum_{k in N(j)} R_jk Sigma_ki          (i in N(j))
  //   Sigma_jj =  R_jj^-1 (R_jj^-T - sum_{k in N(j)} R_jk Sigma_jk^T)
  // (R Sigma = R^-T, block row j, read in columns i > j and j). Sigma_ki for
  // k, i in N(j) lies in the pattern (N(j) is a clique of the filled graph),
  // so this is linear in the number of states in time order. The same
  // blocks as ToLdlt().SelectedInverse(), without building either matrix.
  void MarginalCovariances(std::vector<Eigen::MatrixXd>* covs) const;

 private:
  // A group of rows over a few blocks: [J r] column-major, rows x (width + 1),
  // the columns of its blocks in ascending block order, in data_.
  struct Group {
    int rows = 0;
    int width = 0;
    int num_blocks = 0;
    int next = -1;         // the next pending group of the same first block
    size_t blocks_at = 0;  // in group_blocks_
    size_t data_at = 0;    // in data_
  };
  // One block of R's block row j: R_ji, size_j x size_i column-major.
  struct Entry {
    int block = 0;
    size_t data_at = 0;  // in r_data_
  };
  // Appends a group over blocks (ascending, given) with its data.
  int NewGroup(const int* blocks, int num_blocks, int rows, int width);
  void Push(int group);
  Eigen::Map<const Eigen::MatrixXd> EntryMatrix(int j, int e) const;

  std::vector<int> sizes_;
  std::vector<int> offsets_;
  // Pending row groups, by first block: a list through Group::next, kept in
  // the order the groups came.
  std::vector<Group> groups_;
  std::vector<int> group_blocks_;
  std::vector<double> data_;
  std::vector<int> head_, tail_;
  // Block row j of R: entries entry_begin_[j] .. entry_begin_[j + 1] - 1,
  // (j, R_jj upper triangular) first, then (i, R_ji) for i > j ascending;
  // z_j at offset(j) in z_.
  std::vector<int> entry_begin_;
  std::vector<Entry> entries_;
  std::vector<double> r_data_;
  Eigen::VectorXd z_;
  // Squared norm of every column of J over all rows added: the scale against
  // which a diagonal of R that cancellation has left at rounding level (a
  // block seen only in a fixed combination with an earlier one) is judged.
  Eigen::VectorXd column_norm2_;
  bool factorized_ = false;
  // MarginalCovariances' working copy of Sigma on R's pattern, kept for the
  // next call.
  mutable std::vector<double> sigma_;
};

}  // namespace fgs

#endif  // FGS_SOLVER_BLOCK_QR_H_
