// Evaluation and linearisation of a LeastSquares problem over an ordering
// of the blocks a solver moves: the one place where residual blocks are
// evaluated, robust losses applied (robust_loss.h) and their rows handed to
// the square-root solver (block_qr.h).

#ifndef FGS_SOLVER_CORE_LINEARIZER_H_
#define FGS_SOLVER_CORE_LINEARIZER_H_

#include <functional>
#include <vector>

#include "Eigen/Core"
#include "problems/least_squares.h"
#include "problems/status.h"
#include "solver/core/block_qr.h"
#include "solver/core/exchange.h"

namespace fgs {

// The blocks a solver moves, in elimination order, each over its free
// components (ParameterBlock::TangentSize). The others are held.
//
// And their partition (block_qr.h's BlockPartition), found from the blocks
// themselves: the tail is the run of constant biases and scales at the end
// (the calibration the logs share), and the segments are the runs of one
// log's blocks before it, joined where a residual spans two (all shared:
// one empty segment, then the tail). A residual of shared blocks alone
// (their priors) belongs to the tail; any other, to its log's segment: the
// segment of its first ordered block, or, where that is in the tail (a row
// on a held state and the calibration) or there is none, its log's own,
// made empty for it if the log has no ordered block. So a log's rows stay
// with the log, and the tail's rows are the same whichever logs are here.
// Linearisation, evaluation and factorisation then run part by part on up
// to num_threads threads, and give the same result at every thread count.
//
// With an exchange (core/exchange.h), the problem holds this rank's logs
// (and every shared block, the same on every rank): the sums below, and
// those of EvaluateCost, Linearize and CurvatureAlong, are over every
// rank's parts, and a fault anywhere is every rank's. Each is then a
// collective call, made by every rank alike.
class Ordering {
 public:
  Ordering(const LeastSquares& problem, std::vector<int> blocks,
           int num_threads = 1, const Exchange* exchange = nullptr);

  int num_blocks() const { return static_cast<int>(blocks_.size()); }
  // The problem's block at position i, and the position of a problem block
  // (-1: held).
  int block(int i) const { return blocks_[i]; }
  int position(int problem_block) const { return position_[problem_block]; }
  const std::vector<int>& blocks() const { return blocks_; }
  const std::vector<int>& sizes() const { return sizes_; }
  int offset(int i) const { return offsets_[i]; }
  int dim() const { return offsets_.back(); }

  const BlockPartition& partition() const { return partition_; }
  int num_parts() const {
    return static_cast<int>(partition_.segment_begin.size()) + 1;
  }
  // The residuals of part p, ascending.
  const std::vector<int>& part_residuals(int p) const {
    return part_residuals_[p];
  }
  const Exchange* exchange() const { return partition_.exchange; }

  // k values per part (num_parts() x k, the tail last) summed over every
  // rank's parts, in order, into out (k values).
  void SumParts(int k, const std::vector<double>& per_part, double* out) const;
  // |v|^2 for v in ordering offsets, part by part over every rank's; and
  // |diag(w) v|^2 (no dim()-sized temporary).
  double SquaredNorm(const Eigen::VectorXd& v) const;
  double SquaredNorm(const Eigen::VectorXd& v, const Eigen::VectorXd& w) const;

 private:
  // The sum of of_part(offset, size) over the parts' value ranges, as
  // SumParts sums.
  double PartwiseSum(const std::function<double(int at, int n)>& of_part) const;

  BlockPartition partition_;
  std::vector<std::vector<int>> part_residuals_;
  std::vector<int> blocks_;
  std::vector<int> position_;
  std::vector<int> sizes_;
  std::vector<int> offsets_;
};

// Where an evaluation failed: the residual (-1: none) and what happened;
// with an exchange, the first rank where one did (every rank's verdict),
// and the residual only there.
struct EvaluationFault {
  int residual = -1;
  const char* what = "";
  int rank = -1;
  bool failed() const { return residual >= 0 || rank >= 0; }
};

// The error of a fault, naming its file and line (from the rank where it
// is). Collective, like the evaluation that found it.
Status FaultStatus(const LeastSquares& problem, const Ordering& ordering,
                   const EvaluationFault& fault);

// The error of a failed factorisation (BlockQr::Factorize's bad block, -1
// on the ranks that do not hold it), naming the block. Collective. Sets
// *problem_block (if given) to the problem's block, or -1 on other ranks.
Status UndeterminedStatus(const LeastSquares& problem, const Ordering& ordering,
                          const BlockQr& qr, int bad_block, int component,
                          int* problem_block = nullptr);

// The cost sum rho(|r|^2) / 2 over the active residuals, or a fault (the
// first in residual order). With an ordering, part by part on its threads.
EvaluationFault EvaluateCost(const LeastSquares& problem, double* cost);
EvaluationFault EvaluateCost(const LeastSquares& problem,
                             const Ordering& ordering, double* cost);

// Adds the rows r + J dx of every active residual at the current point into
// qr (made for ordering.sizes() and partition()): J over the free components of
// the ordering's blocks, robust losses applied. *cost as EvaluateCost. weights
// (optional, one per residual block) scale each block's rows.
EvaluationFault Linearize(const LeastSquares& problem, const Ordering& ordering,
                          BlockQr* qr, double* cost,
                          const std::vector<double>* weights = nullptr);

// Along a step v from the point qr was linearised at (its rows r + J dx):
// *slope = r^T J v, the cost's derivative; *gauss_newton = |J v|^2; and
// *second = r^T r_vv, the residuals' own curvature, with r_vv their second
// derivative along v by finite differences,
//   r_vv = 2 (r(x + h v) - r(x) - h J v) / h^2,   h = 0.1,
// so that v^T H v = |J v|^2 + r^T r_vv (H the cost's Hessian). Rows with a
// robust loss (corrected) count in slope and gauss_newton only. False if a
// residual cannot be evaluated at x + h v. The problem's values are
// restored. r_vv (optional) receives r_vv group by group as qr holds the
// rows (empty for the rows with a robust loss), and r_vv_norm2 |r_vv|^2.
bool CurvatureAlong(const LeastSquares& problem, const Ordering& ordering,
                    const BlockQr& qr, const Eigen::VectorXd& v, double* slope,
                    double* gauss_newton, double* second,
                    std::vector<Eigen::VectorXd>* r_vv = nullptr,
                    double* r_vv_norm2 = nullptr);

// r^T J a from the rows qr holds (CurvatureAlong's slope, without
// evaluating a residual). With a the geodesic acceleration of a step v
// (core/trust_region.h), the cost along x + t v + t^2 a / 2 has the
// curvature |J v|^2 + r^T r_vv + r^T J a. Collective.
double SlopeAlong(const Ordering& ordering, const BlockQr& qr,
                  const Eigen::VectorXd& a);

// The values of the ordering's blocks, and putting them back.
std::vector<double> SaveValues(const LeastSquares& problem,
                               const Ordering& ordering);
void RestoreValues(const std::vector<double>& values,
                   const LeastSquares& problem, const Ordering& ordering);

// x += dx over the free components (dx in ordering offsets); angle
// components wrapped to (-pi, pi].
void ApplyStep(const Eigen::VectorXd& dx, const LeastSquares& problem,
               const Ordering& ordering);

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_LINEARIZER_H_
