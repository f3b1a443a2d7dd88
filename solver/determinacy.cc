#include "solver/determinacy.h"

#include <cmath>
#include <string>
#include <unordered_map>

#include "ceres/cost_function.h"
#include "problems/output_file.h"
#include "solver/block_matrix.h"
#include "solver/block_qr.h"
#include "solver/linearization.h"

namespace fgs {
namespace {

// The square-root weight of the first state's prior in the test: its
// information times 1e-8, its standard deviations times 1e4.
constexpr double kPriorWeight = 1e-4;

// Linearises the problem as Linearize does, with the prior's rows weighted.
Status LinearizeWeakPrior(FactorGraph* graph,
                          const std::vector<FactorGraph::Block>& blocks,
                          BlockQr* qr) {
  ceres::Problem& problem = *graph->problem;
  std::unordered_map<const double*, int> index;
  for (size_t i = 0; i < blocks.size(); ++i)
    index[blocks[i].data] = static_cast<int>(i);
  std::vector<ceres::ResidualBlockId> ids;
  problem.GetResidualBlocks(&ids);
  std::vector<double*> params;
  std::vector<Eigen::VectorXd> jac;
  std::vector<double*> jac_ptr;
  std::vector<int> which;
  std::vector<const double*> used;
  Eigen::VectorXd r;
  for (ceres::ResidualBlockId id : ids) {
    problem.GetParameterBlocksForResidualBlock(id, &params);
    const int m = problem.GetCostFunctionForResidualBlock(id)->num_residuals();
    r.resize(m);
    jac.resize(params.size());
    jac_ptr.assign(params.size(), nullptr);
    for (size_t p = 0; p < params.size(); ++p) {
      auto it = index.find(params[p]);
      if (it == index.end()) continue;
      jac[p].resize(m * blocks[it->second].size);
      jac_ptr[p] = jac[p].data();
    }
    double cost = 0.0;
    if (!problem.EvaluateResidualBlock(id, /*apply_loss_function=*/true, &cost,
                                       r.data(), jac_ptr.data()) ||
        !r.allFinite()) {
      return Status::Error("a residual is not finite");
    }
    const double w = id == graph->prior ? kPriorWeight : 1.0;
    r *= w;
    which.clear();
    used.clear();
    for (size_t p = 0; p < params.size(); ++p) {
      if (jac_ptr[p] == nullptr) continue;
      jac[p] *= w;
      if (!jac[p].allFinite()) return Status::Error("a Jacobian is not finite");
      which.push_back(index[params[p]]);
      used.push_back(jac_ptr[p]);
    }
    qr->AddRows(which, used, r.data(), m);
  }
  return Status::Ok();
}

}  // namespace

Status CheckDeterminedByData(const Setup& setup,
                             const std::vector<FactorGraph::Block>& blocks,
                             const std::vector<Eigen::MatrixXd>& covs,
                             FactorGraph* graph) {
  // The parameters to test, by block index.
  std::unordered_map<const double*, int> index;
  for (size_t i = 0; i < blocks.size(); ++i)
    index[blocks[i].data] = static_cast<int>(i);
  std::vector<int> tested;
  for (size_t s = 0; s < graph->sensors.size(); ++s) {
    SensorBlocks& b = graph->sensors[s];
    const SensorSpec& spec = setup.sensors[s];
    if (b.bias_model == ParameterModel::kConstant && b.bias_estimated &&
        !spec.bias.has_prior && b.num_bias_blocks() > 0 &&
        index.count(b.bias(0)) > 0) {
      tested.push_back(index[b.bias(0)]);
    }
    if (b.has_scale && b.scale_estimated && !spec.scale.has_prior &&
        index.count(b.scale_block()) > 0) {
      tested.push_back(index[b.scale_block()]);
    }
  }
  if (tested.empty() || graph->prior == nullptr) return Status::Ok();

  BlockQr qr(BlockSizes(blocks));
  FGS_RETURN_IF_ERROR(LinearizeWeakPrior(graph, blocks, &qr));
  const Status factored = qr.Factorize(BlockLabels(blocks));
  if (!factored.ok()) {
    return Status::Error("covariance: without the prior of the first state, " +
                         factored.message());
  }
  const BlockSymmetricMatrix weak = qr.ToLdlt().SelectedInverse();
  for (int i : tested) {
    const Eigen::MatrixXd& s = *weak.Find(i, i);
    for (int c = 0; c < blocks[i].size; ++c) {
      const double ratio = std::sqrt(s(c, c) / covs[i](c, c));
      if (ratio <= kFollowsPriorRatio) continue;  // a NaN is reported too
      return Status::Error(
          "covariance: " + blocks[i].label +
          " is not determined by the data: it is pinned only by the prior "
          "of the first state (with that prior 1e4 times wider, its standard "
          "deviation" +
          (blocks[i].size > 1 ? " (component " + std::to_string(c + 1) + ")"
                              : std::string()) +
          " grows " + FormatDouble(std::round(ratio)) +
          "-fold); give it a prior (prior_std) or a sensor that observes it");
    }
  }
  return Status::Ok();
}

}  // namespace fgs
