#include "solver/solve_stages.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "solver/ceres_solve.h"
#include "solver/core/linearizer.h"
#include "solver/core/trust_region.h"
#include "solver/scale_log_det.h"

namespace fgs {
namespace {

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.6g", v);
  return buf;
}

// The first stage ends where the remaining Gauss-Newton step is at most one
// posterior standard deviation (Newton decrement <= 1: under half a unit of
// cost left to gain). It only gives the joint stage its start; solved to
// the core's full tolerance, a calibration held where it does not fit (a
// speed offset held at 0 while the vehicle is parked) can leave a flat
// valley that the steps creep along (docs/solver.md, "Two stages").
constexpr double kStatesSettled = 1.0;
// Nor does it run past this many iterations: where the held calibration
// leaves no point that settles, the decrement never falls to 1, and the
// joint stage does better from wherever the first has got to.
constexpr int kStatesIterations = 50;

// One stage: the core from the current values (after Ceres, with it);
// decrement_tolerance > 0 replaces the core's convergence tolerance.
Status Stage(LeastSquares* problem, const std::vector<int>& blocks,
             const std::string& name, double decrement_tolerance,
             const StagedSolveOptions& options, StagedSolveResult* result,
             std::unique_ptr<BlockQr>* qr) {
  const Ordering ordering(*problem, blocks, options.num_threads,
                          options.exchange);
  int ceres_iterations = 0;
  if (options.use_ceres) {
    CeresSolveOptions co;
    co.max_iterations = options.max_iterations;
    co.num_threads = options.num_threads;
    ceres::Solver::Summary summary;
    FGS_RETURN_IF_ERROR(SolveWithCeres(problem, blocks, co, &summary));
    ceres_iterations = static_cast<int>(summary.iterations.size()) - 1;
    if (summary.termination_type != ceres::CONVERGENCE) {
      result->converged = false;
      result->message = "Ceres did not converge in " +
                        std::to_string(ceres_iterations) + " iterations (" +
                        summary.message + ")";
      result->iterations += ceres_iterations;
      result->final_cost = summary.final_cost;
      return Status::Ok();
    }
  }
  TrustRegionOptions to;
  to.max_iterations = options.max_iterations;
  if (decrement_tolerance > 0.0) to.decrement_tolerance = decrement_tolerance;
  if (options.progress != nullptr && options.progress->enabled()) {
    Progress* progress = options.progress;
    const double start = progress->elapsed();
    to.callback = [progress, name, start,
                   &options](const TrustRegionOptions::Iteration& it) {
      progress->Update(name, [&]() {
        std::string line =
            "iteration " + std::to_string(it.iteration) + ", cost " +
            Num(it.cost) +
            (it.decrement >= 0.0 ? ", Newton decrement " + Num(it.decrement)
                                 : std::string());
        const double seconds = progress->elapsed() - start;
        if (options.logs > 0 && seconds > 0.0) {
          // Each iteration evaluates every row at least once.
          line += ", " + std::to_string(options.logs) + " logs, " +
                  Num(options.rows * it.iteration / seconds) + " rows/s";
        }
        return line;
      });
    };
  }
  TrustRegionSummary summary;
  const Status solved = Minimize(problem, ordering, to, &summary, qr);
  result->undetermined_block = summary.undetermined_block;
  FGS_RETURN_IF_ERROR(solved);
  result->iterations += summary.iterations + ceres_iterations;
  result->linearizations += summary.linearizations;
  result->converged = summary.converged();
  result->message = summary.message;
  result->final_cost = summary.final_cost;
  return Status::Ok();
}

// The factorisation at the final point (made if the stage did not leave
// one: not converged, or Ceres's answer) and every block's covariance.
Status Covariances(LeastSquares* problem, const Ordering& ordering,
                   StagedSolveResult* result, std::unique_ptr<BlockQr>* qr) {
  if (*qr == nullptr) {
    *qr = std::make_unique<BlockQr>(ordering.sizes(), ordering.partition());
    double c = 0.0;
    const EvaluationFault g = Linearize(*problem, ordering, qr->get(), &c);
    if (g.failed()) return FaultStatus(*problem, ordering, g);
    int bad = -1, component = 0;
    if (!(*qr)->Factorize(nullptr, &bad, &component)) {
      return UndeterminedStatus(*problem, ordering, **qr, bad, component,
                                &result->undetermined_block);
    }
  }
  // From here on only R is read: the rows go before the selected inverse
  // allocates its own (the fit report evaluates its Jacobians itself).
  (*qr)->ReleaseRows();
  (*qr)->MarginalCovariances(&result->covariances);
  return Status::Ok();
}

constexpr int kMaxLogDetRounds = 8;
constexpr double kLogDetTolerance = 1e-4;

}  // namespace

Status SolveInStages(LeastSquares* problem, const std::vector<int>& first,
                     const std::vector<int>& all,
                     const StagedSolveOptions& options,
                     StagedSolveResult* result) {
  *result = StagedSolveResult();
  const Ordering ordering(*problem, all, options.num_threads, options.exchange);
  double cost = 0.0;
  const EvaluationFault f = EvaluateCost(*problem, ordering, &cost);
  if (f.failed()) return FaultStatus(*problem, ordering, f);
  result->initial_cost = cost;
  std::unique_ptr<BlockQr> qr;
  if (!first.empty() && first.size() != all.size()) {
    StagedSolveOptions states = options;
    states.max_iterations = std::min(options.max_iterations, kStatesIterations);
    FGS_RETURN_IF_ERROR(Stage(problem, first, "solving the states",
                              kStatesSettled, states, result, &qr));
  }
  FGS_RETURN_IF_ERROR(
      Stage(problem, all, "solving", 0.0, options, result, &qr));
  if (!options.compute_covariances) return Status::Ok();
  FGS_RETURN_IF_ERROR(Covariances(problem, ordering, result, &qr));
  // The scales' marginal-likelihood terms (scale_log_det.h), their
  // leverage re-evaluated at each solution until it settles.
  ScaleLeverage held;
  for (int round = 0;
       options.scale_log_det && round < kMaxLogDetRounds && result->converged;
       ++round) {
    const ScaleLeverage now = ComputeScaleLeverage(*problem, ordering, *qr);
    if (now.scale_blocks.empty()) break;
    bool settled = round > 0;
    for (size_t s = 0; settled && s < now.leverage.size(); ++s) {
      settled = std::abs(now.leverage[s] - held.leverage[s]) <=
                kLogDetTolerance * (1.0 + held.leverage[s]);
    }
    if (settled) break;
    SetScaleLogDets(now, problem);
    held = now;
    qr.reset();
    FGS_RETURN_IF_ERROR(
        Stage(problem, all, "solving", 0.0, options, result, &qr));
    FGS_RETURN_IF_ERROR(Covariances(problem, ordering, result, &qr));
  }
  if (!held.scale_blocks.empty()) {
    DeactivateScaleLogDets(problem);
    double c = 0.0;
    if (!EvaluateCost(*problem, ordering, &c).failed()) result->final_cost = c;
  }
  result->factorization = std::move(qr);
  return Status::Ok();
}

}  // namespace fgs
