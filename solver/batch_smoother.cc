#include "solver/batch_smoother.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include "glog/logging.h"
#include "solver/block_matrix.h"
#include "solver/block_qr.h"
#include "solver/linearization.h"

namespace fgs {
namespace {

// Re-linearises at the solver's answer in square-root form and takes a
// Gauss-Newton step if it lowers the cost (on a linear problem one step lands
// on the exact answer, free of the normal equations' rounding). The marginal
// covariances come from that linearisation when the step moved no component
// by more than 1e-8 of its standard deviation (the Jacobians, and so the
// covariances, are then the same to that order); otherwise the problem is
// re-linearised at the new point and the step repeated, at most twice more.
Status PolishAndInvert(const std::vector<FactorGraph::Block>& blocks,
                       FactorGraph* graph, std::vector<Eigen::MatrixXd>* covs,
                       double* final_cost) {
  const std::vector<int> sizes = BlockSizes(blocks);
  const std::vector<std::string> labels = BlockLabels(blocks);
  auto linearize = [&](BlockQr* qr, double* cost) {
    FGS_RETURN_IF_ERROR(Linearize(*graph->problem, blocks, qr, cost));
    const Status factored = qr->Factorize(labels);
    if (!factored.ok())
      return Status::Error("covariance: " + factored.message());
    return Status::Ok();
  };
  auto add = [&](const Eigen::VectorXd& dx) {
    size_t o = 0;
    for (const auto& b : blocks) {
      for (int i = 0; i < b.size; ++i) b.data[i] += dx[o + i];
      o += b.size;
    }
  };
  // True if |dx_i| <= 1e-8 sigma_i for every component.
  auto negligible = [&](const Eigen::VectorXd& dx,
                        const BlockSymmetricMatrix& sigma) {
    size_t o = 0;
    for (size_t j = 0; j < blocks.size(); ++j) {
      const Eigen::MatrixXd& s =
          *sigma.Find(static_cast<int>(j), static_cast<int>(j));
      for (int i = 0; i < blocks[j].size; ++i) {
        if (!(std::abs(dx[o + i]) <= 1e-8 * std::sqrt(std::max(s(i, i), 0.0))))
          return false;
      }
      o += blocks[j].size;
    }
    return true;
  };
  auto qr = std::make_unique<BlockQr>(sizes);
  FGS_RETURN_IF_ERROR(linearize(qr.get(), final_cost));
  BlockSymmetricMatrix sigma{{}};
  for (int pass = 0;; ++pass) {
    const Eigen::VectorXd dx = qr->Step();
    bool moved = false;
    if (dx.allFinite() && dx.lpNorm<Eigen::Infinity>() >= 1e-14) {
      add(dx);
      double cost = 0.0;
      FGS_RETURN_IF_ERROR(EvaluateCost(*graph->problem, &cost));
      // Ties within rounding count as no worse: near the optimum the exact
      // step may evaluate a hair higher (seen: +3e-13 on a cost of 390).
      if (cost <= *final_cost + 1e-12 * std::max(1.0, *final_cost)) {
        *final_cost = cost;
        moved = true;
      } else {
        add(-dx);  // no better: keep the previous point and its factor
      }
    }
    sigma = qr->ToLdlt().SelectedInverse();
    if (!moved || pass == 2 || negligible(dx, sigma)) break;
    qr = std::make_unique<BlockQr>(sizes);
    double cost = 0.0;
    FGS_RETURN_IF_ERROR(linearize(qr.get(), &cost));
  }
  for (size_t i = 0; i < blocks.size(); ++i) {
    (*covs)[i] = *sigma.Find(static_cast<int>(i), static_cast<int>(i));
  }
  return Status::Ok();
}

}  // namespace

Status SolveGraph(const SmootherOptions& options, FactorGraph* graph,
                  ceres::Solver::Summary* summary, bool* converged) {
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.num_threads;
  // A near-Gauss-Newton first step: the initial guess is already close.
  solver.initial_trust_region_radius = 1e8;
  solver.function_tolerance = 1e-12;
  solver.gradient_tolerance = 1e-12;
  solver.parameter_tolerance = 1e-12;
  solver.minimizer_progress_to_stdout = false;
  solver.logging_type =
      options.progress ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  ceres::Solve(solver, graph->problem.get(), summary);
  *converged = summary->termination_type == ceres::CONVERGENCE;
  if (!std::isfinite(summary->final_cost)) {
    return Status::Error("the solver reached a non-finite cost");
  }
  if (summary->termination_type == ceres::FAILURE) {
    return Status::Error("the solver failed: " + summary->message);
  }
  if (!*converged && !options.allow_unconverged) {
    return Status::Error("the solver did not converge in " +
                         std::to_string(summary->iterations.size()) +
                         " iterations (" + summary->message +
                         "); --allow_unconverged writes the result anyway");
  }
  if (!*converged) {
    LOG(WARNING) << "the solver did not converge: " << summary->message;
  }
  return Status::Ok();
}

Status SmoothLog(const Setup& setup, const std::vector<Measurement>& rows,
                 const std::string& log_path, const SmootherOptions& options,
                 SmootherResult* result) {
  FactorGraph graph;
  FGS_RETURN_IF_ERROR(BuildFactorGraph(setup, rows, log_path, &graph));
  InitializeStates(options.initial_guess, &graph);
  FGS_RETURN_IF_ERROR(
      SolveGraph(options, &graph, &result->summary, &result->converged));
  result->final_cost = result->summary.final_cost;

  const std::vector<FactorGraph::Block> blocks = graph.OrderedBlocks();
  std::vector<Eigen::MatrixXd> covs(blocks.size());
  if (options.compute_covariances) {
    FGS_RETURN_IF_ERROR(
        PolishAndInvert(blocks, &graph, &covs, &result->final_cost));
  }

  const int n = graph.dim;
  result->t = graph.times;
  result->x.resize(graph.num_states());
  result->P.resize(graph.num_states());
  std::unordered_map<const double*, int> block_index;
  for (size_t i = 0; i < blocks.size(); ++i)
    block_index[blocks[i].data] = static_cast<int>(i);
  auto cov_of = [&](const double* data, int size) -> Eigen::MatrixXd {
    auto it = block_index.find(data);
    if (it == block_index.end() || !options.compute_covariances) {
      return Eigen::MatrixXd::Zero(size, size);
    }
    return covs[it->second];
  };
  for (int k = 0; k < graph.num_states(); ++k) {
    Eigen::VectorXd x = Eigen::Map<const Eigen::VectorXd>(graph.state(k), n);
    for (int i = 0; i < n; ++i) {
      if (StateIsAngle(graph.state_type, i)) x[i] = WrapAngle(x[i]);
    }
    result->x[k] = x;
    result->P[k] = cov_of(graph.state(k), n);
  }
  result->parameters.clear();
  for (const SensorBlocks& b : graph.sensors) {
    if (b.bias_estimated) {
      for (int j = 0; j < b.num_bias_blocks(); ++j) {
        ParameterEstimate e;
        e.t = b.bias_times[j];
        e.sensor = b.name;
        e.value = Eigen::Map<const Eigen::VectorXd>(b.bias(j), b.bias_dim);
        e.cov = cov_of(b.bias(j), b.bias_dim);
        result->parameters.push_back(std::move(e));
      }
    }
    if (b.has_scale && b.scale_estimated) {
      ParameterEstimate e;
      e.t = graph.times[0];
      e.sensor = b.name + ":scale";
      e.value = Eigen::VectorXd::Constant(1, b.scale);
      e.cov = cov_of(&b.scale, 1);
      result->parameters.push_back(std::move(e));
    }
  }
  for (const Eigen::VectorXd& x : result->x) {
    if (!x.allFinite()) return Status::Error("the estimate is not finite");
  }
  return Status::Ok();
}

}  // namespace fgs
