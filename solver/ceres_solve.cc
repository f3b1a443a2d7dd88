#include "solver/ceres_solve.h"

#include <cmath>

#include "ceres/manifold.h"
#include "ceres/problem.h"
#include "factors/angles.h"

namespace fgs {

ceres::Solver::Options CeresOptions(const CeresSolveOptions& options) {
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  so.max_num_iterations = options.max_iterations;
  so.num_threads = options.num_threads;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  so.logging_type =
      options.log_iterations ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  return so;
}

Status SolveWithCeres(LeastSquares* problem, const std::vector<int>& blocks,
                      const CeresSolveOptions& options,
                      ceres::Solver::Summary* summary) {
  LeastSquares& p = *problem;
  p.HoldNoiseAtCurrentPoint();
  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem cp(po);
  std::vector<bool> moved(p.num_parameter_blocks(), false);
  for (int b : blocks) moved[b] = true;
  std::vector<bool> added(p.num_parameter_blocks(), false);
  auto add_block = [&](int b) {
    if (added[b]) return;
    added[b] = true;
    const ParameterBlock& pb = p.parameter(b);
    cp.AddParameterBlock(pb.data, pb.size);
    if (!moved[b] || pb.TangentSize() == 0) {
      cp.SetParameterBlockConstant(pb.data);
    } else if (pb.fixed != 0) {
      std::vector<int> fixed;
      for (int c = 0; c < pb.size; ++c) {
        if (pb.IsFixed(c)) fixed.push_back(c);
      }
      cp.SetManifold(pb.data, new ceres::SubsetManifold(pb.size, fixed));
    }
  };
  std::vector<double*> params;
  for (int i = 0; i < p.num_residual_blocks(); ++i) {
    const ResidualBlock& r = p.residual(i);
    if (!r.active) continue;
    params.clear();
    for (int k = 0; k < p.num_blocks(i); ++k) {
      add_block(p.blocks(i)[k]);
      params.push_back(p.parameter(p.blocks(i)[k]).data);
    }
    cp.AddResidualBlock(r.cost.get(), const_cast<ceres::LossFunction*>(r.loss),
                        params);
  }
  const ceres::Solver::Options so = CeresOptions(options);
  ceres::Solve(so, &cp, summary);
  for (int b : blocks) {
    const ParameterBlock& pb = p.parameter(b);
    for (int c = 0; c < pb.size; ++c) {
      if (pb.IsAngle(c)) pb.data[c] = WrapAngle(pb.data[c]);
    }
  }
  if (summary->termination_type == ceres::FAILURE ||
      !std::isfinite(summary->final_cost)) {
    return Status::Error("the Ceres solver failed: " + summary->message);
  }
  return Status::Ok();
}

}  // namespace fgs
