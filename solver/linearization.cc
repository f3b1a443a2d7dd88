#include "solver/linearization.h"

#include <cmath>
#include <unordered_map>

#include "ceres/cost_function.h"

namespace fgs {

std::vector<int> BlockSizes(const std::vector<FactorGraph::Block>& blocks) {
  std::vector<int> sizes;
  sizes.reserve(blocks.size());
  for (const auto& b : blocks) sizes.push_back(b.size);
  return sizes;
}

std::vector<std::string> BlockLabels(
    const std::vector<FactorGraph::Block>& blocks) {
  std::vector<std::string> labels;
  labels.reserve(blocks.size());
  for (const auto& b : blocks) labels.push_back(b.label);
  return labels;
}

Status EvaluateCost(ceres::Problem& problem, double* cost) {
  std::vector<ceres::ResidualBlockId> ids;
  problem.GetResidualBlocks(&ids);
  Eigen::VectorXd r;
  *cost = 0.0;
  for (ceres::ResidualBlockId id : ids) {
    r.resize(problem.GetCostFunctionForResidualBlock(id)->num_residuals());
    double c = 0.0;
    if (!problem.EvaluateResidualBlock(id, /*apply_loss_function=*/true, &c,
                                       r.data(), nullptr) ||
        !std::isfinite(c)) {
      return Status::Error("a residual is not finite");
    }
    *cost += c;
  }
  return Status::Ok();
}

Status Linearize(ceres::Problem& problem,
                 const std::vector<FactorGraph::Block>& blocks, BlockQr* qr,
                 double* cost) {
  std::unordered_map<const double*, int> index;
  index.reserve(blocks.size() * 2);
  for (size_t i = 0; i < blocks.size(); ++i) {
    index[blocks[i].data] = static_cast<int>(i);
  }
  *cost = 0.0;
  std::vector<ceres::ResidualBlockId> ids;
  problem.GetResidualBlocks(&ids);
  size_t values = 0;  // an upper bound: held blocks count too
  for (ceres::ResidualBlockId id : ids) {
    const ceres::CostFunction* f = problem.GetCostFunctionForResidualBlock(id);
    int width = 1;
    for (int32_t size : f->parameter_block_sizes()) width += size;
    values += static_cast<size_t>(f->num_residuals()) * width;
  }
  qr->Reserve(ids.size(), values);
  // Buffers reused across residual blocks: one for all of a block's
  // Jacobians (row-major, as Ceres writes them).
  std::vector<double*> params;
  std::vector<double> jac;
  std::vector<double*> jac_ptr;
  std::vector<int> which;
  std::vector<const double*> used_jac;
  std::vector<double> r;
  for (ceres::ResidualBlockId id : ids) {
    problem.GetParameterBlocksForResidualBlock(id, &params);
    const ceres::CostFunction* f = problem.GetCostFunctionForResidualBlock(id);
    const int m = f->num_residuals();
    r.resize(m);
    which.clear();
    size_t size = 0;
    for (double* p : params) {
      auto it = index.find(p);
      which.push_back(it == index.end() ? -1 : it->second);
      if (it != index.end())
        size += static_cast<size_t>(m) * blocks[it->second].size;
    }
    jac.resize(size);
    jac_ptr.assign(params.size(), nullptr);
    size = 0;
    for (size_t p = 0; p < params.size(); ++p) {
      if (which[p] < 0) continue;
      jac_ptr[p] = jac.data() + size;
      size += static_cast<size_t>(m) * blocks[which[p]].size;
    }
    double c = 0.0;
    if (!problem.EvaluateResidualBlock(id, /*apply_loss_function=*/true, &c,
                                       r.data(), jac_ptr.data()) ||
        !std::isfinite(c) ||
        !Eigen::Map<const Eigen::VectorXd>(r.data(), m).allFinite()) {
      return Status::Error("a residual is not finite");
    }
    *cost += c;
    used_jac.clear();
    size_t used = 0;
    for (size_t p = 0; p < params.size(); ++p) {
      if (which[p] < 0) continue;
      const size_t n = static_cast<size_t>(m) * blocks[which[p]].size;
      if (!Eigen::Map<const Eigen::VectorXd>(jac_ptr[p], n).allFinite()) {
        return Status::Error("a Jacobian is not finite at " +
                             blocks[which[p]].label);
      }
      which[used++] = which[p];
      used_jac.push_back(jac_ptr[p]);
    }
    which.resize(used);
    qr->AddRows(which, used_jac, r.data(), m);
  }
  return Status::Ok();
}

}  // namespace fgs
