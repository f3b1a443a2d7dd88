#include "solver/batch_smoother.h"

#include <cmath>

#include "glog/logging.h"
#include "solver/block_matrix.h"
#include "solver/block_qr.h"
#include "solver/linearization.h"

namespace fgs {
namespace {

// Re-linearises at the solver's answer in square-root form, takes
// Gauss-Newton steps while they lower the cost (on a linear problem one step
// lands on the exact answer, free of the normal equations' rounding), and
// returns the marginal covariance of every block at the final point.
Status PolishAndInvert(const std::vector<FactorGraph::Block>& blocks,
                       FactorGraph* graph, std::vector<Eigen::MatrixXd>* covs,
                       double* final_cost) {
  const std::vector<int> sizes = BlockSizes(blocks);
  const std::vector<std::string> labels = BlockLabels(blocks);
  auto linearize = [&](BlockQr* qr, double* cost) {
    FGS_RETURN_IF_ERROR(Linearize(*graph->problem, blocks, qr, cost));
    const Status factored = qr->Factorize(labels);
    if (!factored.ok()) return Status::Error("covariance: " + factored.message());
    return Status::Ok();
  };
  auto add = [&](const Eigen::VectorXd& dx) {
    size_t o = 0;
    for (const auto& b : blocks) {
      for (int i = 0; i < b.size; ++i) b.data[i] += dx[o + i];
      o += b.size;
    }
  };
  BlockQr qr(sizes);
  FGS_RETURN_IF_ERROR(linearize(&qr, final_cost));
  for (int pass = 0; pass < 2; ++pass) {
    const Eigen::VectorXd dx = qr.Step();
    if (!dx.allFinite() || dx.lpNorm<Eigen::Infinity>() < 1e-14) break;
    add(dx);
    BlockQr next(sizes);
    double cost = 0.0;
    FGS_RETURN_IF_ERROR(linearize(&next, &cost));
    if (!(cost <= *final_cost)) {
      add(-dx);  // no better: keep the previous point and its factor
      break;
    }
    *final_cost = cost;
    qr = std::move(next);
  }
  const BlockSymmetricMatrix sigma = qr.ToLdlt().SelectedInverse();
  for (size_t i = 0; i < blocks.size(); ++i) (*covs)[i] = *sigma.Find(i, i);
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
  solver.logging_type = options.progress ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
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
    FGS_RETURN_IF_ERROR(PolishAndInvert(blocks, &graph, &covs, &result->final_cost));
  }

  const int n = graph.dim;
  result->t = graph.times;
  result->x.resize(graph.num_states());
  result->P.resize(graph.num_states());
  std::unordered_map<const double*, int> block_index;
  for (size_t i = 0; i < blocks.size(); ++i) block_index[blocks[i].data] = static_cast<int>(i);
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
