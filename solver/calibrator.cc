#include "solver/calibrator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <set>

#include "factors/whitening.h"
#include "glog/logging.h"
#include "problems/output_file.h"
#include "solver/calibration_problem.h"
#include "solver/core/linearizer.h"
#include "solver/core/parallel_for.h"
#include "solver/noise_estimate.h"
#include "solver/solve_stages.h"

namespace fgs {
namespace {

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3g", v);
  return buf;
}

std::string Join(const std::vector<std::string>& parts,
                 const std::string& sep) {
  std::string out;
  for (const std::string& p : parts) out += (out.empty() ? "" : sep) + p;
  return out;
}

// Every rank's gated rows, in rank (so log) order.
GatedRows GatherGatedRows(const Exchange* exchange, const GatedRows& mine,
                          int num_sensors) {
  if (exchange == nullptr || exchange->size() == 1) return mine;
  std::vector<double> values, all;
  for (const GatedRow& r : mine.rows()) {
    values.insert(values.end(),
                  {static_cast<double>(r.source), static_cast<double>(r.row),
                   static_cast<double>(r.line), static_cast<double>(r.sensor),
                   r.nis, r.threshold});
  }
  exchange->AllGather(values, &all);
  GatedRows out(num_sensors);
  for (size_t i = 0; i + 6 <= all.size(); i += 6) {
    GatedRow r;
    r.source = static_cast<int>(all[i]);
    r.row = static_cast<int>(all[i + 1]);
    r.line = static_cast<int>(all[i + 2]);
    r.sensor = static_cast<int>(all[i + 3]);
    r.nis = all[i + 4];
    r.threshold = all[i + 5];
    out.Add(r);
  }
  return out;
}

// One solve and its analysis.
struct Pass {
  std::unique_ptr<JointProblem> jp;
  StagedSolveResult solved;
  std::vector<int> order;  // the blocks solved, in elimination order
  // Per shared block: the covariance (empty if not estimated) with every
  // prior, and with the logs' first-state priors left out.
  std::vector<Eigen::MatrixXd> cov;
  std::vector<Eigen::MatrixXd> logs_cov;
  // Shared blocks only the first-state priors determine.
  std::set<int> rank_deficient_logs;
  std::vector<NoiseEstimate> noise;
  FitReport fit;
};

// The covariances of the shared blocks with each log's first-state prior
// left out: what the logs alone determine. A log whose trajectory is then
// undetermined (no absolute sensor, no truth) gets its prior back, so the
// test is as strict as its data allow; a shared block the logs leave
// undetermined is named in rank_deficient_logs.
Status LogsOnlyCovariances(JointProblem& jp,
                           const std::vector<SharedBlock>& shared_blocks,
                           int num_threads, const Exchange* exchange,
                           Pass* pass) {
  LeastSquares& problem = jp.problem();
  std::vector<double> weights(problem.num_residual_blocks(), 1.0);
  for (const auto& g : jp.graphs()) weights[g->prior] = 0.0;
  std::vector<int> order = pass->order;
  for (;;) {
    const Ordering ordering(problem, order, num_threads, exchange);
    BlockQr qr(ordering.sizes(), ordering.partition());
    double cost = 0.0;
    const EvaluationFault f =
        Linearize(problem, ordering, &qr, &cost, &weights);
    if (f.failed()) return FaultStatus(problem, ordering, f);
    int bad = -1, component = 0;
    if (qr.Factorize(nullptr, &bad, &component)) {
      // The shared blocks (biases and scales, ordered last) are the
      // ordering's tail (core/linearizer.h), which TailCovariances covers.
      std::vector<Eigen::MatrixXd> covs;
      qr.TailCovariances(&covs);
      for (size_t i = 0; i < shared_blocks.size(); ++i) {
        const int b = jp.Block(shared_blocks[i]);
        if (b >= 0 && ordering.position(b) >= 0) {
          pass->logs_cov[i] = covs[ordering.position(b)];
          CHECK_GT(pass->logs_cov[i].size(), 0)
              << "a shared block off the tail";
        }
      }
      return Status::Ok();
    }
    // The block is on qr.failed_rank() (-1 here if another rank's; a
    // shared block is every rank's), which decides for all.
    const int block = bad >= 0 ? ordering.block(bad) : -1;
    bool handled = false;
    for (size_t i = 0; i < shared_blocks.size() && !handled && block >= 0;
         ++i) {
      if (jp.Block(shared_blocks[i]) != block) continue;
      pass->rank_deficient_logs.insert(static_cast<int>(i));
      order.erase(std::find(order.begin(), order.end(), block));
      handled = true;
    }
    const FactorGraph* log =
        block >= 0 ? jp.GraphOf(problem.parameter(block).source) : nullptr;
    if (!handled && problem.parameter(block).kind != BlockKind::kBias &&
        problem.parameter(block).kind != BlockKind::kScale && log != nullptr &&
        weights[log->prior] == 0.0) {
      weights[log->prior] = 1.0;
      handled = true;
    }
    if (ValueOf(exchange, qr.failed_rank(), handled ? 1.0 : 0.0) == 0.0) {
      return Status::Error(TextOf(
          exchange, qr.failed_rank(),
          block >= 0 ? "calibration: observability: " + problem.Label(block) +
                           " is not determined by the data and priors"
                     : std::string()));
    }
  }
}

// Solves the joint problem; a shared block the problem does not determine
// (no prior, no information) is returned in *undetermined (else -1).
// fleet_rows: the rows of every rank's logs (for the progress lines).
Status RunPass(const Setup& setup, const std::vector<CalibrationLog>& logs,
               const std::vector<SharedBlock>& shared_blocks,
               const std::set<int>& held, const Pass* warm,
               const CalibratorOptions& options, int fleet_rows, Pass* pass,
               int* undetermined) {
  *undetermined = -1;
  pass->jp = std::make_unique<JointProblem>(setup);
  JointProblem& jp = *pass->jp;
  const Exchange* exchange = options.share.exchange;
  FGS_RETURN_IF_ERROR(jp.Build(setup, logs, shared_blocks, held,
                               warm != nullptr ? warm->jp.get() : nullptr,
                               options.share, options.num_threads,
                               options.progress));
  const std::vector<int> states = jp.StateBlocks();
  pass->order = states;
  for (size_t i = 0; i < shared_blocks.size(); ++i) {
    const int b = jp.Block(shared_blocks[i]);
    if (b >= 0 && held.count(static_cast<int>(i)) == 0)
      pass->order.push_back(b);
  }
  StagedSolveOptions so;
  so.use_ceres = options.use_ceres;
  so.max_iterations = options.max_iterations;
  so.num_threads = options.num_threads;
  so.progress = options.progress;
  so.scale_log_det = options.scale_log_det;
  so.exchange = exchange;
  so.logs = options.share.num_logs > 0 ? options.share.num_logs
                                       : static_cast<int>(logs.size());
  so.rows = fleet_rows;
  const Status s = SolveInStages(&jp.problem(),
                                 warm == nullptr ? states : std::vector<int>(),
                                 pass->order, so, &pass->solved);
  if (!s.ok()) {
    for (size_t i = 0; i < shared_blocks.size(); ++i) {
      if (pass->solved.undetermined_block >= 0 &&
          jp.Block(shared_blocks[i]) == pass->solved.undetermined_block) {
        *undetermined = static_cast<int>(i);
        return Status::Ok();
      }
    }
    return Status::Error("calibration: " + s.message());
  }
  const StagedSolveResult& solved = pass->solved;
  if (!solved.converged && !options.allow_unconverged) {
    return Status::Error("calibration: the solver " + solved.message +
                         "; --allow_unconverged writes the result anyway");
  }
  if (!solved.converged) {
    LOG(WARNING) << "the solver " << solved.message;
  }
  const Ordering ordering(jp.problem(), pass->order, options.num_threads,
                          exchange);
  pass->cov.assign(shared_blocks.size(), Eigen::MatrixXd());
  pass->logs_cov.assign(shared_blocks.size(), Eigen::MatrixXd());
  for (size_t i = 0; i < shared_blocks.size(); ++i) {
    const int b = jp.Block(shared_blocks[i]);
    if (b >= 0 && ordering.position(b) >= 0) {
      pass->cov[i] = solved.covariances[ordering.position(b)];
    }
  }
  pass->fit = MakeFitReport(jp.problem(), ordering, solved.factorization.get());
  if (options.estimate_noise) {
    std::vector<const FactorGraph*> graphs;
    for (const auto& g : jp.graphs()) graphs.push_back(g.get());
    FGS_RETURN_IF_ERROR(EstimateNoise(setup, graphs, ordering,
                                      *solved.factorization, &pass->noise));
  }
  // Not needed from here on: freed before the next factorisation is made.
  pass->solved.factorization.reset();
  return LogsOnlyCovariances(jp, shared_blocks, options.num_threads, exchange,
                             pass);
}

// The largest change of a noise std in one round, in units of its own
// statistical uncertainty sqrt(1 / (2 dof)); the setup takes the new R.
double UpdateNoise(const std::vector<NoiseEstimate>& noise, Setup* work) {
  double change = 0.0;
  for (size_t s = 0; s < work->sensors.size(); ++s) {
    const NoiseEstimate& n = noise[s];
    if (!n.updated) continue;
    const Eigen::VectorXd a = work->sensors[s].R.diagonal().cwiseSqrt();
    const Eigen::VectorXd b = n.new_R.diagonal().cwiseSqrt();
    const double uncertainty = std::sqrt(1.0 / (2.0 * n.dof));
    change = std::max(
        change, ((b - a).cwiseAbs().cwiseQuotient(a)).maxCoeff() / uncertainty);
    work->sensors[s].R = n.new_R;
  }
  return change;
}

// Why a target is not observable, or "" if it is.
std::string Unobservable(const SharedBlock& b, const ParameterSpec& p,
                         const Pass& pass, const std::set<int>& held, int i) {
  if (pass.jp->Block(b) < 0) return "no log has rows of it";
  if (held.count(i) > 0) {
    return "the logs do not determine it (it has no prior and the problem "
           "is rank-deficient in it)";
  }
  if (pass.rank_deficient_logs.count(i) > 0) {
    return "only the setup's prior on the first state determines it, not the "
           "logs (no prior of its own; the problem without the first-state "
           "priors is rank-deficient in it)";
  }
  const Eigen::MatrixXd& logs_cov = pass.logs_cov[i];
  if (!p.has_prior || logs_cov.rows() != b.dim) return "";
  for (int k = 0; k < b.dim; ++k) {
    const double prior_std = std::sqrt(p.prior_cov(k, k));
    const double logs_std = std::sqrt(logs_cov(k, k));
    const double ratio = logs_std / prior_std;
    if (ratio > kUnobservableStdRatio) {
      return "the logs hardly determine it: its std from the logs, " +
             Num(logs_std) + ", is " + Num(ratio) + " of its prior std " +
             Num(prior_std) +
             (b.dim > 1 ? " (component " + std::to_string(k + 1) + ")" : "") +
             ", above " + Num(kUnobservableStdRatio);
    }
  }
  return "";
}

}  // namespace

Status LoadCalibrationLogs(const Setup& setup,
                           const std::vector<std::string>& log_paths,
                           const std::vector<std::string>& truth_paths,
                           std::vector<CalibrationLog>* logs, int num_threads) {
  logs->clear();
  if (log_paths.empty())
    return Status::Error("no logs given (--logs a.csv,b.csv,...)");
  if (!truth_paths.empty() && truth_paths.size() != log_paths.size()) {
    return Status::Error(
        "--truths names " + std::to_string(truth_paths.size()) +
        " file(s) but --logs names " + std::to_string(log_paths.size()) +
        ": give one truth per log, in the same order");
  }
  // Each log (and its truth) on its own, the logs on the threads; the first
  // fault in the lists' order is the one reported, as in one pass.
  const int n = static_cast<int>(log_paths.size());
  std::vector<CalibrationLog> loaded(n);
  std::vector<Status> status(n);
  auto load = [&](int i) -> Status {
    CalibrationLog& log = loaded[i];
    log.path = log_paths[i];
    FGS_RETURN_IF_ERROR(ReadLog(log.path, setup, &log.rows));
    if (log.rows.empty())
      return Status::AtLine(log.path, 0, "the log has no rows");
    std::string truth_note;
    if (!truth_paths.empty()) {
      log.has_truth = true;
      FGS_RETURN_IF_ERROR(
          ReadStateTable(truth_paths[i], setup.state_dim(), &log.truth));
      if (log.truth.has_cov) {
        return Status::AtLine(truth_paths[i], 1,
                              "a truth gives state columns only (t,x1..xn or a "
                              "subset), not covariances");
      }
      FGS_RETURN_IF_ERROR(CheckTruthCoversLog(log.truth, log.rows, log.path));
      std::vector<int> cols = log.truth.columns;
      std::sort(cols.begin(), cols.end());
      std::string names;
      for (int c : cols)
        names += (names.empty() ? "x" : ",x") + std::to_string(c + 1);
      truth_note = ", truth " + truth_paths[i] + ": " +
                   std::to_string(log.truth.t.size()) + " rows of " + names;
    }
    VLOG(1) << "loaded " << log.path << ": " << log.rows.size() << " rows"
            << truth_note;
    return Status::Ok();
  };
  ParallelFor(num_threads, n, [&](int i) { status[i] = load(i); });
  for (int i = 0; i < n; ++i) FGS_RETURN_IF_ERROR(status[i]);
  *logs = std::move(loaded);
  return Status::Ok();
}

Status CheckCalibrationTargets(const Setup& setup) {
  bool any_target = false;
  for (const SharedBlock& b : FindSharedBlocks(setup)) any_target |= b.target;
  if (!any_target) {
    return Status::AtLine(setup.path, 0,
                          "the setup asks for no calibration: give a sensor a "
                          "bias or scale with model: constant and no value");
  }
  return Status::Ok();
}

Status Calibrate(const Setup& setup, const std::vector<CalibrationLog>& logs,
                 const CalibratorOptions& options, CalibrationResult* result) {
  *result = CalibrationResult();
  const std::vector<SharedBlock> shared_blocks = FindSharedBlocks(setup);
  FGS_RETURN_IF_ERROR(CheckCalibrationTargets(setup));
  if (logs.empty()) return Status::Error("no logs to calibrate from");
  const Exchange* exchange = options.share.exchange;
  if (exchange != nullptr && exchange->size() > 1 && options.use_ceres) {
    return Status::Error(
        "calibration: --solver=ceres runs in one process only, not on "
        "several MPI ranks");
  }

  // Every rank's rows.
  double rows = 0.0, fleet_rows = 0.0;
  for (const CalibrationLog& log : logs) rows += log.rows.size();
  SumOverParts(exchange, 1, {rows}, {0.0}, &fleet_rows);
  result->num_rows = static_cast<int>(fleet_rows);

  Setup work = setup;
  std::set<int> held;
  std::unique_ptr<Pass> pass;
  double previous_change = 0.0;
  for (int round = 0;;) {
    auto next = std::make_unique<Pass>();
    int undetermined = -1;
    FGS_RETURN_IF_ERROR(RunPass(work, logs, shared_blocks, held, pass.get(),
                                options, result->num_rows, next.get(),
                                &undetermined));
    result->iterations += next->solved.iterations;
    ++result->solves;
    if (undetermined >= 0) {
      // A parameter the problem does not determine is held at its prior's
      // mean and the rest solved again: a solve over it has no answer.
      held.insert(undetermined);
      if (!options.allow_unobservable) {
        return Status::Error(
            shared_blocks[undetermined].name +
            " is not observable: the logs do not determine it (it has no "
            "prior and the problem is rank-deficient in it) "
            "(--allow_unobservable writes the rest)");
      }
      LOG(WARNING) << "holding " << shared_blocks[undetermined].name
                   << " at its prior value and solving again: the logs do "
                      "not determine it";
      continue;
    }
    pass = std::move(next);
    if (!options.estimate_noise) break;
    ++round;
    result->noise_rounds = round;
    const double change = UpdateNoise(pass->noise, &work);
    // The rounds converge geometrically; what is still to come is about
    // change rho / (1 - rho), rho the ratio of the last two changes.
    const double rho =
        previous_change > 0.0 ? std::min(change / previous_change, 0.95) : 0.5;
    const double remaining = change * rho / (1.0 - rho);
    previous_change = change;
    if (options.progress != nullptr) {
      options.progress->Update("re-estimating the noise", [&]() {
        return "round " + std::to_string(round) + ", largest change " +
               Num(change) + " of its uncertainty";
      });
    }
    if (std::max(change, remaining) <= options.noise_tolerance) break;
    if (round >= options.max_noise_rounds) {
      LOG(WARNING) << "the noise estimate still changed by " << Num(change)
                   << " of its uncertainty after " << round
                   << " rounds; writing the last";
      break;
    }
  }

  // Parameters and their observability.
  JointProblem& jp = *pass->jp;
  result->setup = work;
  result->final_cost = pass->solved.final_cost;
  result->converged = pass->solved.converged;
  result->message = pass->solved.message;
  result->fit = pass->fit;
  result->gated = GatherGatedRows(exchange, jp.gated(),
                                  static_cast<int>(setup.sensors.size()));
  double states = 0.0, fleet_states = 0.0;
  for (const auto& g : jp.graphs()) states += g->num_states();
  SumOverParts(exchange, 1, {states}, {0.0}, &fleet_states);
  result->num_states = static_cast<int>(fleet_states);
  for (size_t i = 0; i < shared_blocks.size(); ++i) {
    const SharedBlock& b = shared_blocks[i];
    if (!b.target) continue;
    const SensorSpec& spec = setup.sensors[b.sensor];
    const ParameterSpec& p = b.is_scale ? spec.scale : spec.bias;
    CalibratedParameter c;
    c.sensor = spec.name;
    c.is_scale = b.is_scale;
    c.name = b.name;
    c.value = Eigen::Map<const Eigen::VectorXd>(jp.Data(b), b.dim);
    c.cov = pass->cov[i];
    c.has_prior = p.has_prior;
    if (p.has_prior) c.prior_cov = p.prior_cov;
    if (pass->logs_cov[i].size() > 0)
      c.logs_std = pass->logs_cov[i].diagonal().cwiseSqrt();
    c.why = Unobservable(b, p, *pass, held, static_cast<int>(i));
    c.observable = c.why.empty();
    if (!c.observable) {
      result->unobservable.push_back(c.name + " is not observable: " + c.why);
    }
    // Written when the full problem determines it.
    c.written = c.cov.size() > 0 && IsSymmetricPositiveDefinite(c.cov);
    if (c.written) {
      ParameterSpec& out = b.is_scale ? result->setup.sensors[b.sensor].scale
                                      : result->setup.sensors[b.sensor].bias;
      out.has_value = true;
      out.value = c.value;
      out.has_prior = true;
      out.prior_cov = 0.5 * (c.cov + c.cov.transpose());
      out.cov_given = true;
    }
    result->parameters.push_back(std::move(c));
  }
  if (options.estimate_noise) {
    result->noise = pass->noise;
    for (size_t s = 0; s < result->noise.size(); ++s) {
      result->noise[s].old_R = setup.sensors[s].R;
    }
  }
  if (!result->unobservable.empty()) {
    if (!options.allow_unobservable) {
      return Status::Error(Join(result->unobservable, "; ") +
                           " (--allow_unobservable writes the rest)");
    }
    for (const std::string& m : result->unobservable) LOG(WARNING) << m;
  }
  return Status::Ok();
}

Status WriteCalibratedSetup(const std::string& path,
                            const CalibrationResult& result) {
  return WriteFileAtomically(path, SetupToYaml(result.setup));
}

}  // namespace fgs
