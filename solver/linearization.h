// Linearises a Ceres problem at its current point, over chosen parameter
// blocks, into the square-root information form (BlockQr): every residual
// block's whitened residual and Jacobians, robust losses applied as Ceres
// applies them. Blocks not listed are held fixed.

#ifndef FGS_SOLVER_LINEARIZATION_H_
#define FGS_SOLVER_LINEARIZATION_H_

#include <string>
#include <vector>

#include "ceres/problem.h"
#include "problems/factor_graph.h"
#include "problems/status.h"
#include "solver/block_qr.h"

namespace fgs {

// Fills *qr (made for the blocks' sizes) and *cost = |r|^2 / 2. Fails if a
// residual or Jacobian is not finite. The cost functions are evaluated
// directly (not through Problem::EvaluateResidualBlock), so the blocks must
// not have a manifold: their Jacobians would be the ambient ones. (The
// calibrator, whose truths hold components by a SubsetManifold, linearises
// through the Problem, in the tangent spaces.)
Status Linearize(ceres::Problem& problem,
                 const std::vector<FactorGraph::Block>& blocks, BlockQr* qr,
                 double* cost);

// *cost = |r|^2 / 2 with robust losses applied, residuals only (no
// Jacobians). Fails if a residual is not finite.
Status EvaluateCost(ceres::Problem& problem, double* cost);

std::vector<int> BlockSizes(const std::vector<FactorGraph::Block>& blocks);
std::vector<std::string> BlockLabels(
    const std::vector<FactorGraph::Block>& blocks);

}  // namespace fgs

#endif  // FGS_SOLVER_LINEARIZATION_H_
