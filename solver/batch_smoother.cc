#include "solver/batch_smoother.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>

#include "factors/angles.h"
#include "factors/motion_prediction.h"
#include "problems/factor_graph.h"
#include "problems/state_interpolation.h"
#include "solver/core/linearizer.h"
#include "solver/determinacy.h"
#include "solver/solve_stages.h"

namespace fgs {
namespace {

// Takes the gated rows out of the solve, and records them.
void TakeOutGatedRows(const std::vector<Measurement>& rows,
                      const std::vector<GatedMeasurement>& gated,
                      FactorGraph* graph, GatedRows* record) {
  *record = GatedRows(static_cast<int>(graph->sensors.size()));
  for (const GatedMeasurement& g : gated) {
    const MeasurementEntry& m = graph->measurements[g.measurement];
    graph->problem->residual(m.residual).active = false;
    GatedRow row;
    row.row = m.row;
    row.line = rows[m.row].line;
    row.sensor = m.sensor;
    row.nis = g.nis;
    row.threshold = g.threshold;
    record->Add(row);
  }
  record->SortByRow();
}

// The estimate at time t of a row that shares state k: the state moved by
// the motion model's mean over the offset, its covariance F P F^T + Q.
void MoveEstimate(const FactorGraph& graph, int k, double t,
                  const Eigen::MatrixXd& P, Eigen::VectorXd* x,
                  Eigen::MatrixXd* Px) {
  const int n = graph.dim;
  const MotionModelInfo& motion = *graph.motion;
  const double dt = t - graph.times[k];
  const double* xk = graph.state(k);
  x->resize(n);
  motion.propagate(xk, dt, x->data());
  // F by central differences of the mean motion.
  Eigen::MatrixXd F(n, n);
  Eigen::VectorXd a(n), b(n), plus(n), minus(n);
  for (int c = 0; c < n; ++c) {
    a = Eigen::Map<const Eigen::VectorXd>(xk, n);
    b = a;
    const double h = 1e-6 * std::max(1.0, std::abs(a[c]));
    a[c] += h;
    b[c] -= h;
    motion.propagate(a.data(), dt, plus.data());
    motion.propagate(b.data(), dt, minus.data());
    F.col(c) = (plus - minus) / (2.0 * h);
  }
  *Px = F * P * F.transpose();
  std::unique_ptr<ceres::CostFunction> cost(
      motion.create_cost(std::abs(dt), graph.setup->motion_noise.data()));
  MotionPrediction p;
  if (PredictMotion(cost.get(), motion, xk, std::abs(dt), &p)) *Px += p.Q;
  for (int c = 0; c < n; ++c) {
    if (motion.IsAngle(c)) (*x)[c] = WrapAngle((*x)[c]);
  }
}

void CollectResult(const std::vector<Measurement>& rows,
                   const FactorGraph& graph, const Ordering& ordering,
                   const std::vector<Eigen::MatrixXd>& covs,
                   SmootherResult* result) {
  const LeastSquares& problem = *graph.problem;
  const int n = graph.dim;
  auto cov_of = [&](int block, int size) -> Eigen::MatrixXd {
    const int pos = ordering.position(block);
    if (pos < 0 || covs.empty()) return Eigen::MatrixXd::Zero(size, size);
    // A block with fixed components: zeros in their rows and columns.
    const ParameterBlock& b = problem.parameter(block);
    if (b.fixed == 0) return covs[pos];
    Eigen::MatrixXd full = Eigen::MatrixXd::Zero(size, size);
    std::vector<int> free;
    for (int c = 0; c < size; ++c) {
      if (!b.IsFixed(c)) free.push_back(c);
    }
    for (size_t i = 0; i < free.size(); ++i) {
      for (size_t j = 0; j < free.size(); ++j) {
        full(free[i], free[j]) = covs[pos](i, j);
      }
    }
    return full;
  };
  result->t.clear();
  result->x.clear();
  result->P.clear();
  // States, and the distinct row times that share one a little apart.
  size_t next = 0;
  std::vector<double> extra;
  auto add = [&](double t, Eigen::VectorXd x, Eigen::MatrixXd P) {
    result->t.push_back(t);
    result->x.push_back(std::move(x));
    result->P.push_back(std::move(P));
  };
  result->t.reserve(graph.num_states());
  result->x.reserve(graph.num_states());
  result->P.reserve(graph.num_states());
  for (int k = 0; k < graph.num_states(); ++k) {
    Eigen::VectorXd x = Eigen::Map<const Eigen::VectorXd>(graph.state(k), n);
    for (int c = 0; c < n; ++c) {
      if (graph.motion->IsAngle(c)) x[c] = WrapAngle(x[c]);
    }
    Eigen::MatrixXd P = cov_of(graph.state_block[k], n);
    extra.clear();
    for (; next < graph.measurements.size() &&
           graph.measurements[next].state == k;
         ++next) {
      const double t = rows[graph.measurements[next].row].t;
      if (t != graph.times[k]) extra.push_back(t);
    }
    std::sort(extra.begin(), extra.end());
    extra.erase(std::unique(extra.begin(), extra.end()), extra.end());
    bool state_added = false;
    for (double t : extra) {
      if (t > graph.times[k] && !state_added) {
        add(graph.times[k], x, P);
        state_added = true;
      }
      Eigen::VectorXd xt;
      Eigen::MatrixXd Pt;
      MoveEstimate(graph, k, t, P, &xt, &Pt);
      add(t, std::move(xt), std::move(Pt));
    }
    if (!state_added) add(graph.times[k], std::move(x), std::move(P));
  }
  result->parameters.clear();
  for (const SensorBlocks& b : graph.sensors) {
    if (b.bias_estimated) {
      for (int j = 0; j < b.num_bias_blocks(); ++j) {
        ParameterEstimate e;
        e.t = b.bias_times[j];
        e.sensor = b.name;
        e.value = Eigen::Map<const Eigen::VectorXd>(b.bias(j), b.bias_dim);
        const ParameterBlock& pb = problem.parameter(b.bias_block[j]);
        for (int c = 0; c < b.bias_dim; ++c) {
          if (pb.IsAngle(c)) e.value[c] = WrapAngle(e.value[c]);
        }
        e.cov = cov_of(b.bias_block[j], b.bias_dim);
        result->parameters.push_back(std::move(e));
      }
    }
    if (b.has_scale && b.scale_estimated) {
      ParameterEstimate e;
      e.t = graph.times[0];
      e.sensor = b.name + ":scale";
      e.value = Eigen::VectorXd::Constant(1, *b.scale_value());
      e.cov = cov_of(b.scale_block, 1);
      result->parameters.push_back(std::move(e));
    }
  }
}

}  // namespace

Status SmoothLog(const Setup& setup, const std::vector<Measurement>& rows,
                 const std::string& log_path, const SmootherOptions& options,
                 SmootherResult* result) {
  *result = SmootherResult();
  FactorGraph graph;
  FGS_RETURN_IF_ERROR(BuildFactorGraph(setup, rows, log_path, &graph));
  result->num_states = graph.num_states();
  std::vector<GatedMeasurement> gated;
  if (options.initial_states != nullptr) {
    FGS_RETURN_IF_ERROR(
        CheckGivesEveryState(*options.initial_states, graph.dim));
    InitializeStates(InitialGuess::kPrior, &graph, &gated);
    SetStatesFromTable(*options.initial_states, &graph);
  } else {
    InitializeStates(options.initial_guess, &graph, &gated, &result->start);
  }
  TakeOutGatedRows(rows, gated, &graph, &result->gated);

  const std::vector<int> all = graph.OrderedBlocks(true);
  const std::vector<int> states = graph.OrderedBlocks(false);
  StagedSolveOptions so;
  so.use_ceres = options.solver == BatchSolver::kCeres;
  result->used_ceres = so.use_ceres;
  so.max_iterations = options.max_iterations;
  so.num_threads = options.num_threads;
  so.compute_covariances = true;  // the fit report needs the leverage
  so.scale_log_det = options.scale_log_det;
  so.progress = options.progress;
  StagedSolveResult solved;
  auto named = [&](const Status& s) {
    if (s.ok() || s.message().rfind(log_path, 0) == 0) return s;
    return Status::AtLine(log_path, 0, s.message());
  };
  FGS_RETURN_IF_ERROR(
      named(SolveInStages(graph.problem, states, all, so, &solved)));
  result->converged = solved.converged;
  result->message = solved.message;
  result->iterations = solved.iterations;
  result->linearizations = solved.linearizations;
  result->initial_cost = solved.initial_cost;
  result->final_cost = solved.final_cost;
  if (!solved.converged && !options.allow_unconverged) {
    return Status::AtLine(log_path, 0,
                          "the solver " + solved.message +
                              "; --allow_unconverged writes the result anyway");
  }
  const Ordering ordering(*graph.problem, all);
  FGS_RETURN_IF_ERROR(named(
      CheckDeterminedByData(*graph.problem, ordering, solved.covariances)));
  result->fit =
      MakeFitReport(*graph.problem, ordering, solved.factorization.get());
  // The factorisation (R and the selected inverse, the rows already
  // released: most of the solve's memory) is done with; free it before the
  // result is made.
  solved.factorization.reset();
  CollectResult(rows, graph, ordering,
                options.compute_covariances ? solved.covariances
                                            : std::vector<Eigen::MatrixXd>(),
                result);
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
