#include "solver/batch_smoother.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <unordered_map>
#include <utility>

#include "ceres/iteration_callback.h"
#include "glog/logging.h"
#include "problems/output_file.h"
#include "solver/block_matrix.h"
#include "solver/block_qr.h"
#include "solver/determinacy.h"
#include "solver/gating.h"
#include "solver/linearization.h"

namespace fgs {
namespace {

// The Gauss-Newton path from the initial guess (BatchSolver::kAuto): at most
// this many linearisations, each step at most kAutoStepRatio of the one
// before, before it leaves the problem to Ceres. From the EKF + RTS guess
// the data/ scenarios settle in 1 (linear) to 5 (data/turn, whose ct guess
// starts at 100 times the final cost) linearisations, each step 30 to 100
// times smaller than the one before; the bench in 2.
constexpr int kAutoPasses = 6;
constexpr double kAutoStepRatio = 0.5;

// The hand-over test of SolveGraph, run by Ceres after every iteration.
class HandOver : public ceres::IterationCallback {
 public:
  ceres::CallbackReturnType operator()(
      const ceres::IterationSummary& s) override {
    const double off = std::abs(s.relative_decrease - 1.0);
    if (s.iteration > 0 && s.step_is_successful && s.cost_change >= 0.0 &&
        (off < 1e-6 || (s.cost_change < 0.5 && off < 0.1))) {
      handed_over = true;
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }
  bool handed_over = false;
};

}  // namespace

Status PolishAndComputeCovariances(
    const std::vector<FactorGraph::Block>& blocks, FactorGraph* graph,
    std::vector<Eigen::MatrixXd>* covs, double* final_cost, bool* settled,
    int* passes, const PolishOptions& options, double* initial_cost) {
  const int max_passes = std::max(1, options.max_passes);
  covs->resize(blocks.size());
  *settled = false;
  if (passes != nullptr) *passes = 1;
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
  // The standard deviations of the current marginal covariances.
  auto std_devs = [&](const BlockQr& qr) {
    Eigen::VectorXd std_dev(qr.dim());
    for (size_t j = 0; j < blocks.size(); ++j) {
      std_dev.segment(qr.offset(static_cast<int>(j)), blocks[j].size) =
          (*covs)[j].diagonal().cwiseMax(0.0).cwiseSqrt();
    }
    return std_dev;
  };
  // max_i |dx_i| / sigma_i (infinite if a component is not finite). A step
  // is negligible if this is at most 1e-6: the point then moved by a
  // millionth of its uncertainty, which changes the Jacobians and the
  // covariances by that fraction of their change over one standard
  // deviation, and the error left is the next step's, smaller still by the
  // Gauss-Newton contraction (30 to 200 times on data/ and the bench).
  constexpr double kNegligible = 1e-6;
  auto largest = [&](const Eigen::VectorXd& dx,
                     const Eigen::VectorXd& std_dev) {
    double worst = 0.0;
    for (Eigen::Index i = 0; i < dx.size(); ++i) {
      const double a = std::abs(dx[i]);
      double ratio = 0.0;
      if (a <= kNegligible * std_dev[i]) {
        if (std_dev[i] > 0.0) ratio = a / std_dev[i];
      } else {
        ratio = a / std_dev[i];  // a zero sigma gives infinity
        if (std::isnan(ratio)) ratio = std::numeric_limits<double>::infinity();
      }
      worst = std::max(worst, ratio);
    }
    return worst;
  };
  // A step is kept if the cost does not rise; ties within rounding count as
  // no worse (near the optimum the exact step may evaluate a hair higher,
  // seen: +3e-13 on a cost of 390).
  auto no_worse = [](double cost, double before) {
    return cost <= before + 1e-12 * std::max(1.0, before);
  };
  auto qr = std::make_unique<BlockQr>(sizes);
  std::unique_ptr<BlockQr> spare;
  FGS_RETURN_IF_ERROR(linearize(qr.get(), final_cost));
  if (initial_cost != nullptr) *initial_cost = *final_cost;
  // The covariances of the first factor scale the negligible test in every
  // pass (the later points lie within a small fraction of a standard
  // deviation of it; the last step is tested again against the final
  // covariances), and are the answer unless the problem is re-linearised.
  qr->MarginalCovariances(covs);
  const Eigen::VectorXd std_dev = std_devs(*qr);
  bool covs_are_current = true;
  Eigen::VectorXd last;  // the last step taken, if it was negligible
  double previous = std::numeric_limits<double>::infinity();
  for (int pass = 0;; ++pass) {
    const Eigen::VectorXd dx = qr->Step();
    if (!dx.allFinite()) break;
    const double step = largest(dx, std_dev);
    *settled = step <= kNegligible;
    if (options.progress) {
      LOG(INFO) << "Gauss-Newton pass " << pass + 1 << ": cost "
                << FormatDouble(*final_cost) << ", step " << step
                << " standard deviations at most";
    }
    if (!*settled && options.max_step_ratio > 0.0 &&
        !(step <= options.max_step_ratio * previous)) {
      break;  // not contracting: not settled, the step is not taken
    }
    previous = step;
    if (dx.lpNorm<Eigen::Infinity>() < 1e-14) break;
    add(dx);
    if (*settled || pass + 1 == max_passes) {
      // The last step: its cost alone decides whether to keep it (the
      // covariances stay those of the current factor).
      double cost = 0.0;
      FGS_RETURN_IF_ERROR(EvaluateCost(*graph->problem, &cost));
      if (no_worse(cost, *final_cost)) {
        *final_cost = cost;
      } else {
        add(-dx);
      }
      if (*settled) last = dx;
      break;
    }
    // Re-linearise at the new point (into the spare factor, whose buffers
    // are reused); its cost decides whether to keep it.
    if (spare == nullptr) {
      spare = std::make_unique<BlockQr>(sizes);
    } else {
      spare->Clear();
    }
    double cost = 0.0;
    FGS_RETURN_IF_ERROR(linearize(spare.get(), &cost));
    if (!no_worse(cost, *final_cost)) {
      add(-dx);  // no better: keep the previous point and its factor
      *settled = false;
      break;
    }
    *final_cost = cost;
    std::swap(qr, spare);
    covs_are_current = false;
    if (passes != nullptr) ++*passes;
  }
  if (!covs_are_current) {
    qr->MarginalCovariances(covs);
    // The negligible test once more, against the covariances handed out.
    if (*settled && last.size() > 0 &&
        largest(last, std_devs(*qr)) > kNegligible)
      *settled = false;
  }
  return Status::Ok();
}

PolishOptions GaussNewtonFromGuessOptions(const SmootherOptions& options) {
  PolishOptions polish;
  polish.max_passes = std::min(kAutoPasses, options.max_iterations + 1);
  polish.max_step_ratio = kAutoStepRatio;
  polish.progress = options.progress;
  return polish;
}

Status SolveGraph(const SmootherOptions& options, FactorGraph* graph,
                  ceres::Solver::Summary* summary, bool* converged,
                  bool hand_over, bool* handed_over) {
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
  HandOver hand_over_test;
  if (hand_over) solver.callbacks.push_back(&hand_over_test);
  ceres::Solve(solver, graph->problem.get(), summary);
  if (handed_over != nullptr) *handed_over = hand_over_test.handed_over;
  *converged = summary->termination_type == ceres::CONVERGENCE;
  if (!std::isfinite(summary->final_cost)) {
    return Status::Error("the solver reached a non-finite cost");
  }
  if (summary->termination_type == ceres::FAILURE) {
    return Status::Error("the solver failed: " + summary->message);
  }
  if (hand_over_test.handed_over) return Status::Ok();
  if (!*converged && !options.allow_unconverged) {
    // iterations[0] is the starting point.
    return Status::Error(
        "the solver did not converge in " +
        std::to_string(std::max<int>(
            0, static_cast<int>(summary->iterations.size()) - 1)) +
        " iterations (" + summary->message +
        "); --allow_unconverged writes the result anyway");
  }
  // Not converged but allowed: the caller reports it (converged is false).
  return Status::Ok();
}

namespace {

// A solver fault, named: "log: fault". If the fault is a cost that is not
// finite, the first row whose cost is not finite is named by its line:
// looked for first at the graph's starting point (every state at the prior's
// mean: a row whose cost overflows there is absurd, e.g. a value of 1e308,
// and the filter has spread its damage to every state since), then at the
// current estimate; the prior's or a motion cost is named likewise.
Status NameFault(const Status& fault, bool not_finite, const Setup& setup,
                 const std::vector<Measurement>& rows,
                 const std::string& log_path, FactorGraph& graph) {
  if (!not_finite) return Status::AtLine(log_path, 0, fault.message());
  std::vector<double> r;
  auto scan = [&](FactorGraph& g, const std::string& where, Status* named) {
    ceres::Problem& problem = *g.problem;
    auto finite = [&](ceres::ResidualBlockId id) {
      r.resize(problem.GetCostFunctionForResidualBlock(id)->num_residuals());
      double cost = 0.0;
      return problem.EvaluateResidualBlock(id, /*apply_loss_function=*/true,
                                           &cost, r.data(), nullptr) &&
             std::isfinite(cost);
    };
    for (const MeasurementEntry& m : g.measurements) {
      if (finite(m.id)) continue;
      *named = Status::AtLine(
          log_path, rows[m.row].line,
          "the cost of this row (sensor '" + g.sensors[m.sensor].name +
              "') is not finite " + where + " (" + fault.message() + ")");
      return true;
    }
    if (g.prior != nullptr && !finite(g.prior)) {
      *named = Status::AtLine(log_path, 0,
                              "the prior's cost is not finite " + where + " (" +
                                  fault.message() + ")");
      return true;
    }
    for (size_t k = 0; k < g.motion.size(); ++k) {
      if (finite(g.motion[k])) continue;
      *named = Status::AtLine(
          log_path, 0,
          "the motion cost from t=" + FormatDouble(g.times[k]) +
              " to t=" + FormatDouble(g.times[k + 1]) + " is not finite " +
              where + " (" + fault.message() + ")");
      return true;
    }
    return false;
  };
  Status named;
  FactorGraph start;
  if (BuildFactorGraph(setup, rows, log_path, &start).ok() &&
      scan(start, "at the prior's mean", &named)) {
    return named;
  }
  if (scan(graph, "at the estimate", &named)) return named;
  return Status::AtLine(log_path, 0, fault.message());
}

// Reports the rows the filter gated (in row order, counted per sensor) and
// takes them out of the graph.
void TakeOutGatedRows(const Setup& setup, const std::vector<Measurement>& rows,
                      const std::vector<GatedMeasurement>& gated,
                      FactorGraph* graph, SmootherResult* result) {
  result->gated.clear();
  result->gated_per_sensor.assign(setup.sensors.size(), 0);
  for (const GatedMeasurement& g : gated) {
    const MeasurementEntry& m = graph->measurements[g.measurement];
    SmootherResult::GatedRow row;
    row.row = m.row;
    row.line = rows[m.row].line;
    row.sensor = m.sensor;
    row.nis = g.nis;
    row.threshold = g.threshold;
    result->gated.push_back(row);
    ++result->gated_per_sensor[m.sensor];
  }
  std::sort(result->gated.begin(), result->gated.end(),
            [](const SmootherResult::GatedRow& a,
               const SmootherResult::GatedRow& b) { return a.row < b.row; });
  RemoveGatedMeasurements(gated, graph);
}

}  // namespace

Status SmoothLog(const Setup& setup, const std::vector<Measurement>& rows,
                 const std::string& log_path, const SmootherOptions& options,
                 SmootherResult* result) {
  FactorGraph graph;
  FGS_RETURN_IF_ERROR(BuildFactorGraph(setup, rows, log_path, &graph));
  std::vector<GatedMeasurement> gated;
  InitializeStates(options.initial_guess, &graph, &gated);
  TakeOutGatedRows(setup, rows, gated, &graph, result);
  // Solver and covariance faults name the log (and a row whose cost is not
  // finite).
  auto named = [&](const Status& s) {
    if (s.ok()) return s;
    const bool not_finite =
        !std::isfinite(result->summary.final_cost) ||
        result->summary.termination_type == ceres::FAILURE ||
        s.message().find("not finite") != std::string::npos;
    return NameFault(s, not_finite, setup, rows, log_path, graph);
  };
  const std::vector<FactorGraph::Block> blocks = graph.OrderedBlocks();
  std::vector<Eigen::MatrixXd> covs(blocks.size());
  result->used_ceres = false;
  result->ceres_iterations = 0;
  result->gauss_newton_passes = 0;
  bool solved = false;
  if (options.solver == BatchSolver::kAuto) {
    // Gauss-Newton in square-root form straight from the initial guess. It
    // is final if it settles (a negligible step, the cost not raised) within
    // kAutoPasses linearisations, and within max_iterations steps that were
    // not negligible; on any fault or if it does not settle, the guess is
    // put back and Ceres solves from it exactly as with kCeres (the faults
    // are then reported from there).
    std::vector<double> guess;
    for (const auto& b : blocks)
      guess.insert(guess.end(), b.data, b.data + b.size);
    bool settled = false;
    int passes = 0;
    double initial_cost = 0.0, cost = 0.0;
    const Status s = PolishAndComputeCovariances(
        blocks, &graph, &covs, &cost, &settled, &passes,
        GaussNewtonFromGuessOptions(options), &initial_cost);
    result->gauss_newton_passes = passes;
    if (s.ok() && settled && std::isfinite(cost)) {
      solved = true;
      result->converged = true;
      result->final_cost = cost;
      ceres::Solver::Summary& summary = result->summary;
      summary = ceres::Solver::Summary();
      summary.termination_type = ceres::CONVERGENCE;
      summary.initial_cost = initial_cost;
      summary.final_cost = cost;
      summary.message =
          "Gauss-Newton (square root) from the initial guess settled in " +
          std::to_string(passes) + " linearisations; Ceres not run";
      if (options.progress) LOG(INFO) << summary.message;
    } else {
      if (options.progress) {
        LOG(INFO) << "Gauss-Newton (square root) from the initial guess did "
                     "not settle in "
                  << passes << " linearisations ("
                  << (s.ok() ? "steps not negligible" : s.message())
                  << "); Ceres solves from the initial guess";
      }
      size_t o = 0;
      for (const auto& b : blocks) {
        std::copy(guess.begin() + o, guess.begin() + o + b.size, b.data);
        o += b.size;
      }
    }
  }
  if (!solved) {
    // With covariances, Ceres hands over to the square-root Gauss-Newton
    // passes once its steps are Gauss-Newton steps (see SolveGraph).
    result->used_ceres = true;
    bool handed_over = false;
    FGS_RETURN_IF_ERROR(
        named(SolveGraph(options, &graph, &result->summary, &result->converged,
                         options.compute_covariances, &handed_over)));
    result->final_cost = result->summary.final_cost;
    if (options.compute_covariances) {
      bool settled = false;
      int passes = 0;
      PolishOptions polish;
      polish.progress = options.progress;
      FGS_RETURN_IF_ERROR(named(PolishAndComputeCovariances(
          blocks, &graph, &covs, &result->final_cost, &settled, &passes,
          polish)));
      result->gauss_newton_passes += passes;
      if (handed_over && settled) result->converged = true;
      if (handed_over && !settled) {
        // The passes did not settle where Ceres handed over: Ceres finishes
        // by its own criteria (its iterations appended to the first run's),
        // and the passes run again from its answer.
        ceres::Solver::Summary first = result->summary;
        FGS_RETURN_IF_ERROR(named(
            SolveGraph(options, &graph, &result->summary, &result->converged)));
        first.iterations.insert(first.iterations.end(),
                                result->summary.iterations.begin() + 1,
                                result->summary.iterations.end());
        result->summary.iterations = std::move(first.iterations);
        FGS_RETURN_IF_ERROR(named(PolishAndComputeCovariances(
            blocks, &graph, &covs, &result->final_cost, &settled, &passes,
            polish)));
        result->gauss_newton_passes += passes;
      }
    }
    result->ceres_iterations = std::max<int>(
        0, static_cast<int>(result->summary.iterations.size()) - 1);
  }
  // A parameter without a prior that only the first state's prior pins is
  // reported, not estimated (solver/determinacy.h).
  if (options.compute_covariances) {
    FGS_RETURN_IF_ERROR(
        named(CheckDeterminedByData(setup, blocks, covs, &graph)));
  }

  const int n = graph.dim;
  result->t = graph.times;
  result->x.resize(graph.num_states());
  result->P.resize(graph.num_states());
  std::unordered_map<const double*, int> block_index;
  for (size_t i = 0; i < blocks.size(); ++i)
    block_index[blocks[i].data] = static_cast<int>(i);
  // Each block's covariance is taken once, so it is moved out.
  auto cov_of = [&](const double* data, int size) -> Eigen::MatrixXd {
    auto it = block_index.find(data);
    if (it == block_index.end() || !options.compute_covariances) {
      return Eigen::MatrixXd::Zero(size, size);
    }
    return std::move(covs[it->second]);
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
  // Never hand out a NaN: every value and covariance must be finite.
  bool finite = true;
  for (const Eigen::VectorXd& x : result->x) finite = finite && x.allFinite();
  for (const Eigen::MatrixXd& P : result->P) finite = finite && P.allFinite();
  for (const ParameterEstimate& p : result->parameters) {
    finite = finite && p.value.allFinite() && p.cov.allFinite();
  }
  if (!finite) {
    return Status::AtLine(log_path, 0,
                          "the estimate or its covariance is not finite");
  }
  return Status::Ok();
}

}  // namespace fgs
