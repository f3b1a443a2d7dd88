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
//
// Damping (Levenberg-Marquardt). Factorize(damping) solves
//   min |r + J dx|^2 + |D dx|^2,   D = diag(damping),
// by appending the rows of D to each block's stack. The rows added stay, so
// the same linearisation is factorised again with another damping (a
// rejected trust-region step costs a factorisation, not a linearisation).
//
// Partitioned elimination (BlockPartition). When the blocks fall into
// segments, each of which its rows tie only to itself and to a tail of
// shared blocks after all segments (a log's states, and the calibration
// every log shares), each segment is eliminated on its own, on its own
// thread, and its storage is its own: what it leaves on the tail blocks (a
// small row group, usually one, at most as many rows as the tail has
// columns) is the log's reduced system, its Schur complement onto the shared
// blocks in square-root form. Those are then stacked in segment order under
// the tail's own rows, and the tail is eliminated last. The order
// of every stack is the one a single pass over the blocks would make, so
// the factorisation is the same, bit for bit, at every thread count and as
// without the partition; the back substitution and the selected inverse run
// tail first, then the segments in parallel.

#ifndef FGS_SOLVER_CORE_BLOCK_QR_H_
#define FGS_SOLVER_CORE_BLOCK_QR_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "problems/status.h"

namespace fgs {

// Segments [segment_begin[s], segment_begin[s + 1]) (the last ending at
// tail_begin) and the tail [tail_begin, n). Every row group's blocks lie in
// one segment and the tail, or in the tail alone. The default: one segment
// of every block, no tail.
//
// With an exchange (core/exchange.h) the segments here are this rank's, the
// others' are on the other ranks, and the tail is every rank's: the
// segments' rows on the tail are gathered from every rank in global order,
// and every rank eliminates the same tail. Factorize, SquaredZ and the
// column norms are then collective.
class Exchange;
struct BlockPartition {
  std::vector<int> segment_begin;  // ascending, from 0; empty: {0}
  int tail_begin = -1;             // -1: n (no tail)
  int num_threads = 1;
  const Exchange* exchange = nullptr;  // null: every segment is here
};

class BlockQr {
 public:
  explicit BlockQr(std::vector<int> block_sizes,
                   BlockPartition partition = BlockPartition());

  int num_blocks() const { return static_cast<int>(sizes_.size()); }
  int dim() const { return offsets_.back(); }
  int offset(int i) const { return offsets_[i]; }
  int block_size(int i) const { return sizes_[i]; }
  int num_threads() const { return num_threads_; }
  // The parts: the segments, then the tail (the last part, maybe empty).
  int num_parts() const { return static_cast<int>(parts_.size()); }

  // Makes room for num_groups AddRows calls totalling about num_doubles
  // values (m x (width + 1) each) in a part, and for what factorising
  // carries on, so that the buffers are not regrown and copied (an optional
  // hint).
  void Reserve(size_t num_groups, size_t num_doubles, int part = 0);

  // Empties the rows and the factorisation, keeping every buffer's capacity,
  // for another linearisation over the same blocks (no fresh memory, and so
  // no page faults, on the second and later passes).
  void Clear();

  // Adds m rows r + sum_k J_k dx_{blocks[k]}; jacobians[k] is m x
  // size(blocks[k]), row-major. Blocks may come in any order. tag (e.g. the
  // residual's index) names the rows for InputRows. part: the part the rows
  // belong to (-1: that of their first block); rows on tail blocks alone
  // may belong to a segment (a log's row on its held state and the shared
  // calibration), which passes them on to the tail as they are. Calls for
  // different parts may run on different threads at once; FinishRows then
  // ends the adding.
  void AddRows(const std::vector<int>& blocks,
               const std::vector<const double*>& jacobians, const double* r,
               int m, int tag = -1, int part = -1);
  // Ends a round of AddRows (the readers below call it if need be, but not
  // safely from several threads at once).
  void FinishRows();
  // After Factorize: frees the rows added and the groups that eliminating
  // made, keeping R, z and the column norms, when all that is left to do
  // is read R (Step, the covariances). Factorize and the readers of the
  // rows (InputRows, SolveNormalOfRows) may not be called after it, until
  // Clear.
  void ReleaseRows();

  // Factorises the rows added, with the damping rows damping_scale *
  // diag(damping) (dim() values; null: none; the scale saves the caller a
  // dim()-sized vector per damping). May be called again, with another
  // damping. Fails, with *bad_block and *bad_component (if given) naming
  // it, when block j is not determined by the rows (a diagonal of R_jj
  // below 1e-9 of its column's norm in the stack, or 1e-12 of its norm over
  // all rows). With an exchange, the block may be another rank's:
  // failed_rank() holds it, and *bad_block is -1 on every other rank (a
  // tail block: every rank's).
  bool Factorize(const double* damping = nullptr, int* bad_block = nullptr,
                 int* bad_component = nullptr, double damping_scale = 1.0);
  int failed_rank() const { return failed_rank_; }

  // The step dx = -R^-1 z (of the damped problem, if it was damped).
  Eigen::VectorXd Step() const;
  // |z|^2 (summed part by part, in order): twice the decrease of the linearised
  // cost over the step (the damped cost, if damped). Undamped, it is the
  // squared Newton decrement g^T H^-1 g: the gradient in the posterior's own
  // scale.
  double SquaredZ() const;
  // The squared norm of each column of J over the rows added.
  const Eigen::VectorXd& ColumnNorms2() const {
    Seal();
    return column_norm2_;
  }

  // The rows added, group by group, part by part and within a part in the
  // order they came: their tag, r, and J dx for a dx over every block.
  int num_input_groups() const;
  // The groups of part p: first .. end - 1.
  void InputGroupRange(int p, int* first, int* end) const;
  int input_tag(int group) const;
  // (The buffers keep their capacity: no allocation per group.)
  void InputRows(int group, const Eigen::VectorXd& dx, std::vector<double>* r,
                 std::vector<double>* j_dx) const;
  // After Factorize: (R^T R)^-1 J^T w = (J^T J + D^2)^-1 J^T w, for w given
  // input group by input group (w[group] has its rows; empty: zero). With
  // an exchange, J^T w sums every rank's rows (collective).
  Eigen::VectorXd SolveNormalOfRows(
      const std::vector<Eigen::VectorXd>& w_by_group) const;

  // The marginal covariance of every block: the diagonal blocks of
  // (R^T R)^-1, by the selected inverse on R's pattern, j descending, with
  // N(j) the blocks i > j of R's block row j:
  //   Sigma_ji = -R_jj^-1 sum_{k in N(j)} R_jk Sigma_ki          (i in N(j))
  //   Sigma_jj =  R_jj^-1 (R_jj^-T - sum_{k in N(j)} R_jk Sigma_jk^T)
  // (R Sigma = R^-T, block row j, read in columns i > j and j). Sigma_ki for
  // k, i in N(j) lies in the pattern (N(j) is a clique of the filled graph),
  // so this is linear in the number of states in time order. The same
  void MarginalCovariances(std::vector<Eigen::MatrixXd>* covs) const;
  // The same for the tail's blocks alone (the rest of *covs left empty):
  // the tail is eliminated last, so its covariance needs only its own rows
  // of R, and none of the segments' memory or time. (CovarianceBlock reads
  // only what MarginalCovariances made.)
  void TailCovariances(std::vector<Eigen::MatrixXd>* covs) const;
  // After MarginalCovariances: the covariance Sigma_ji (size_j x size_i,
  // column-major) of blocks j <= i that share a row of R (any two blocks a
  // residual touches do), or null outside R's pattern.
  const double* CovarianceBlock(int j, int i) const;

 private:
  // A group of rows over a few blocks: [J r] column-major, rows x (width + 1),
  // the columns of its blocks in ascending block order, in its part's data.
  // (32 bytes: there are about three per block.)
  struct Group {
    Group() : rows(0), direct(false), made(false) {}
    int rows : 30;
    bool direct : 1;  // a segment's rows on the tail alone
    bool made : 1;    // made by a factorisation (else rows added)
    int width = 0;
    int num_blocks = 0;
    int next = -1;  // the next pending group of the same first block
    int tag = -1;
    uint32_t blocks_at = 0;  // in group_blocks
    size_t data_at = 0;      // in data, or made if made
  };
  // One block of R's block row j: R_ji, size_j x size_i column-major.
  struct Entry {
    int block = 0;
    size_t data_at = 0;  // in r_data
  };
  // A part's own storage: its row groups (the rows added, then what its
  // factorisations made) and its blocks' rows of R.
  struct Part {
    int begin = 0, end = 0;  // its blocks
    std::vector<Group> groups;
    std::vector<int> group_blocks;
    // The values of the rows added, and of the groups a factorisation
    // made: apart, so that each is sized once (the rows added exactly, by
    // Reserve) and a factorisation never copies the rows added to grow.
    std::vector<double> data;
    std::vector<double> made;
    // The made groups not yet eliminated (or passed on to the tail). When
    // none is, the next one is written at the start of made again: in time
    // order each made group is eliminated at the next block, so made holds
    // one group at a time instead of one per block.
    int made_pending = 0;
    std::vector<Entry> entries;
    std::vector<double> r_data;
    // The groups and values the rows added occupy (the rest a factorisation
    // made), once a factorisation has run.
    size_t input_groups = 0;
    size_t input_group_blocks = 0;
    bool has_input_marks = false;
    // A segment's: the groups its elimination left on the tail, and its
    // rows' squared column norms over the tail's columns.
    std::vector<int> to_tail;
    std::vector<int> direct;  // its input groups on the tail alone
    std::vector<double> tail_norm2;
    // MarginalCovariances' Sigma on the part's rows of R.
    std::vector<double> sigma;
  };
  // Appends a group over blocks (ascending, given) with its values, zeroed:
  // rows added, or (made) a factorisation's.
  int NewGroup(Part* part, const int* blocks, int num_blocks, int rows,
               int width, bool made);
  static double* GroupData(Part* part, const Group& g) {
    return (g.made ? part->made : part->data).data() + g.data_at;
  }
  static const double* GroupData(const Part& part, const Group& g) {
    return (g.made ? part.made : part.data).data() + g.data_at;
  }
  void Push(Part* part, int group);
  // Puts the rows added back in the pending lists, dropping what an earlier
  // factorisation made.
  void Restart(Part* part);
  // Eliminates the part's blocks; false, naming the block, if one is not
  // determined.
  bool Eliminate(Part* part, const double* damping, double damping_scale,
                 int* bad_block, int* bad_component);
  // R x = sign rhs over one part's blocks (x of the later blocks known), and
  // the selected inverse over them.
  void Substitute(const Part& part, const Eigen::VectorXd& rhs, double sign,
                  Eigen::VectorXd* x) const;
  void SelectedInverse(Part* part, std::vector<Eigen::MatrixXd>* covs) const;
  Eigen::Map<const Eigen::MatrixXd> EntryMatrix(int j, int e) const;
  const Entry& EntryAt(int j, int e) const {
    return parts_[part_of_block_[j]].entries[row_begin_[j] + e];
  }
  int RowEntries(int j) const { return row_end_[j] - row_begin_[j]; }
  void Seal() const;
  // The part an input group (a global index) belongs to.
  int PartOfGroup(int group) const;
  // Copies every segment's rows on the tail (every rank's, with an
  // exchange) into the tail's pending lists, in segment order.
  void StackOnTail();

  std::vector<int> sizes_;
  std::vector<int> offsets_;
  int num_threads_ = 1;
  const Exchange* exchange_ = nullptr;
  int failed_rank_ = 0;
  int tail_begin_ = 0;
  std::vector<int> part_of_block_;
  // mutable: the selected inverse's Sigma, and sealing (FinishRows, done by
  // the first reader if the adder did not).
  mutable std::vector<Part> parts_;
  // Pending row groups, by first block (indices into the block's part): a
  // list through Group::next, kept in the order the groups came.
  std::vector<int> head_, tail_;
  // Block row j of R: its part's entries row_begin_[j] .. row_end_[j] - 1,
  // (j, R_jj upper triangular) first, then (i, R_ji) for i > j ascending;
  // z_j at offset(j) in z_.
  std::vector<int> row_begin_, row_end_;
  Eigen::VectorXd z_;
  // Squared norm of every column of J over all rows added: the scale against
  // which a diagonal of R that cancellation has left at rounding level (a
  // block seen only in a fixed combination with an earlier one) is judged.
  mutable Eigen::VectorXd column_norm2_;
  // The first input group of each part, and the total (after sealing).
  mutable std::vector<int> input_first_;
  mutable bool sealed_ = false;
  bool factorized_ = false;
  bool rows_released_ = false;
  mutable bool has_sigma_ = false;
};

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_BLOCK_QR_H_
