#include "solver/linearization.h"

#include <cmath>
#include <unordered_map>

#include "ceres/cost_function.h"
#include "ceres/loss_function.h"
#include "glog/logging.h"

namespace fgs {
namespace {

// One residual block at the problem's current point, evaluated by its cost
// function directly (Problem::EvaluateResidualBlock's bookkeeping and
// validity sweeps cost as much as the small costs themselves), with the
// robust loss applied as Ceres applies it (internal/ceres/corrector.cc):
// with s = |r|^2 and rho(s),
//   sqrt(rho') (I - alpha r r^T / s) J,   sqrt(rho') / (1 - alpha) r,
//   alpha = 1 - sqrt(1 + 2 s rho'' / rho')  (0 if s = 0 or rho'' <= 0),
// and the cost rho(s) / 2. jacobians[k] (row-major, m x block size) may be
// null. False if the cost function fails.
bool EvaluateBlock(const ceres::CostFunction& f,
                   const ceres::LossFunction* loss, double const* const* params,
                   const std::vector<int>& sizes, double* r, double** jacobians,
                   double* cost) {
  const int m = f.num_residuals();
  if (!f.Evaluate(params, r, jacobians)) return false;
  double sq = 0.0;
  for (int i = 0; i < m; ++i) sq += r[i] * r[i];
  if (loss == nullptr) {
    *cost = 0.5 * sq;
    return true;
  }
  double rho[3];
  loss->Evaluate(sq, rho);
  *cost = 0.5 * rho[0];
  const double sqrt_rho1 = std::sqrt(rho[1]);
  double residual_scaling = sqrt_rho1, alpha_sq_norm = 0.0;
  if (sq != 0.0 && rho[2] > 0.0) {
    const double alpha = 1.0 - std::sqrt(1.0 + 2.0 * sq * rho[2] / rho[1]);
    residual_scaling = sqrt_rho1 / (1.0 - alpha);
    alpha_sq_norm = alpha / sq;
  }
  if (jacobians != nullptr) {
    for (size_t k = 0; k < sizes.size(); ++k) {
      double* j = jacobians[k];
      if (j == nullptr) continue;
      const int cols = sizes[k];
      for (int c = 0; c < cols; ++c) {
        double rj = 0.0;
        for (int i = 0; i < m; ++i) rj += r[i] * j[i * cols + c];
        for (int i = 0; i < m; ++i) {
          j[i * cols + c] =
              sqrt_rho1 * (j[i * cols + c] - alpha_sq_norm * r[i] * rj);
        }
      }
    }
  }
  for (int i = 0; i < m; ++i) r[i] *= residual_scaling;
  return true;
}

}  // namespace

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
  std::vector<double> r;
  std::vector<double*> params;
  std::vector<int> no_sizes;
  *cost = 0.0;
  for (ceres::ResidualBlockId id : ids) {
    const ceres::CostFunction* f = problem.GetCostFunctionForResidualBlock(id);
    problem.GetParameterBlocksForResidualBlock(id, &params);
    r.resize(f->num_residuals());
    double c = 0.0;
    if (!EvaluateBlock(*f, problem.GetLossFunctionForResidualBlock(id),
                       params.data(), no_sizes, r.data(), nullptr, &c) ||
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
    // The cost functions' own Jacobians are in the ambient space.
    DCHECK(!problem.HasManifold(blocks[i].data)) << blocks[i].label;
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
  std::vector<int> jac_sizes;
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
    jac_sizes.clear();
    for (size_t p = 0; p < params.size(); ++p) {
      jac_sizes.push_back(which[p] < 0 ? 0 : blocks[which[p]].size);
    }
    double c = 0.0;
    if (!EvaluateBlock(*f, problem.GetLossFunctionForResidualBlock(id),
                       params.data(), jac_sizes, r.data(), jac_ptr.data(),
                       &c) ||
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
