#include "solver/calibrator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "Eigen/Eigenvalues"
#include "ceres/iteration_callback.h"
#include "ceres/solver.h"
#include "factors/whitening.h"
#include "glog/logging.h"
#include "problems/factor_graph.h"
#include "problems/output_file.h"
#include "problems/truth_constraints.h"
#include "solver/block_matrix.h"
#include "solver/block_qr.h"
#include "solver/gating.h"
#include "solver/initializer.h"
#include "solver/linearization.h"

namespace fgs {
namespace {

using RowMajorMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// A constant bias or scale shared by the logs: a calibration target (model
// constant, no value) or an earlier calibration entering as a prior (value
// and cov), which is estimated with the rest but not written.
struct SharedBlock {
  int sensor = 0;
  bool is_scale = false;
  int dim = 0;
  bool target = false;
  std::string name;
};

std::string ParameterName(const std::string& sensor, bool is_scale) {
  return "sensor '" + sensor + "' " + (is_scale ? "scale" : "bias");
}

std::vector<SharedBlock> FindSharedBlocks(const Setup& setup) {
  std::vector<SharedBlock> blocks;
  for (size_t s = 0; s < setup.sensors.size(); ++s) {
    const SensorSpec& spec = setup.sensors[s];
    for (bool is_scale : {false, true}) {
      const ParameterSpec& p = is_scale ? spec.scale : spec.bias;
      if (p.model != ParameterModel::kConstant || !p.estimated()) continue;
      SharedBlock b;
      b.sensor = static_cast<int>(s);
      b.is_scale = is_scale;
      b.dim = is_scale ? 1 : spec.type->dim;
      b.target = !p.has_value;
      b.name = ParameterName(spec.name, is_scale);
      blocks.push_back(b);
    }
  }
  return blocks;
}

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3g", v);
  return buf;
}

// Fast removal of residual blocks, for the rows a gate takes out, only when
// some sensor has a gate (it costs memory and time to keep).
ceres::Problem::Options JointProblemOptions(const Setup& setup) {
  ceres::Problem::Options options = FactorGraphProblemOptions();
  for (const SensorSpec& s : setup.sensors) {
    options.enable_fast_removal = options.enable_fast_removal || s.gate > 0.0;
  }
  return options;
}

// One problem over every log.
struct JointProblem {
  explicit JointProblem(const Setup& setup)
      : problem(JointProblemOptions(setup)), shared(setup) {}

  double* Data(const SharedBlock& b) {
    return b.is_scale ? &shared.scale[b.sensor] : shared.bias[b.sensor].data();
  }
  bool Added(const SharedBlock& b) const {
    return b.is_scale ? shared.scale_added[b.sensor]
                      : shared.bias_added[b.sensor];
  }

  // Declared first: destroyed after the graphs that point into it.
  ceres::Problem problem;
  SharedParameters shared;
  std::vector<std::unique_ptr<FactorGraph>> graphs;
  std::vector<StateConstraints> constraints;
  // Per log: the rows its filter gated (indices into the graph's
  // measurements as built) and their rows in the log, taken out of the
  // problem.
  std::vector<std::vector<GatedMeasurement>> gated;
  std::vector<std::vector<int>> gated_rows;
};

Status BuildJointProblem(const Setup& setup,
                         const std::vector<CalibrationLog>& logs,
                         const std::vector<SharedBlock>& shared_blocks,
                         const std::set<int>& held, const JointProblem* warm,
                         const CalibratorOptions& options,
                         std::unique_ptr<JointProblem>* out) {
  auto jp = std::make_unique<JointProblem>(setup);
  for (size_t i = 0; i < logs.size(); ++i) {
    const CalibrationLog& log = logs[i];
    FactorGraphOptions o;
    o.problem = &jp->problem;
    o.shared = &jp->shared;
    if (log.has_truth) {
      o.extra_times = TruthStateTimes(log.truth, setup.prior_t, log.rows);
    }
    auto graph = std::make_unique<FactorGraph>();
    FGS_RETURN_IF_ERROR(
        BuildFactorGraph(setup, log.rows, log.path, o, graph.get()));
    jp->graphs.push_back(std::move(graph));
  }
  for (int h : held) {
    const SharedBlock& b = shared_blocks[h];
    if (jp->Added(b)) jp->problem.SetParameterBlockConstant(jp->Data(b));
  }
  // The starting point: the previous round's answer, or the EKF/RTS pass
  // at the parameters' prior values.
  const bool warm_ok =
      warm != nullptr && warm->graphs.size() == jp->graphs.size();
  if (warm_ok) {
    for (const SharedBlock& b : shared_blocks) {
      if (!b.is_scale) {
        jp->shared.bias[b.sensor] = warm->shared.bias[b.sensor];
      } else {
        jp->shared.scale[b.sensor] = warm->shared.scale[b.sensor];
      }
    }
  }
  auto reset = [&](const SharedBlock& b) {  // to the prior's value
    const ParameterSpec& p = b.is_scale ? setup.sensors[b.sensor].scale
                                        : setup.sensors[b.sensor].bias;
    std::copy(p.value.data(), p.value.data() + b.dim, jp->Data(b));
  };
  jp->constraints.resize(logs.size());
  jp->gated.resize(logs.size());
  jp->gated_rows.resize(logs.size());
  for (size_t i = 0; i < logs.size(); ++i) {
    FactorGraph& g = *jp->graphs[i];
    // The gate's verdicts come from the first pass's filter, with the
    // setup's R, and stay for the later passes: a row is in or out of the
    // calibration once and for all (the graphs are built alike, so the
    // indices carry over).
    if (warm_ok) {
      jp->gated[i] = warm->gated[i];
      jp->gated_rows[i] = warm->gated_rows[i];
      RemoveGatedMeasurements(jp->gated[i], &g);
    }
    if (warm_ok && warm->graphs[i]->states.size() == g.states.size()) {
      g.states = warm->graphs[i]->states;
      for (size_t s = 0; s < g.sensors.size(); ++s) {
        if (g.sensors[s].shared_bias == nullptr) {
          g.sensors[s].bias_values = warm->graphs[i]->sensors[s].bias_values;
        }
      }
    } else if (warm_ok) {
      InitializeStates(InitialGuess::kSmoother, &g);
    } else {
      InitializeStates(InitialGuess::kSmoother, &g, &jp->gated[i]);
      for (const GatedMeasurement& m : jp->gated[i]) {
        jp->gated_rows[i].push_back(g.measurements[m.measurement].row);
      }
      RemoveGatedMeasurements(jp->gated[i], &g);
    }
    if (logs[i].has_truth) {
      if (!warm_ok) InitializeFromTruth(logs[i].truth, &g);
      ApplyTruth(logs[i].truth, &g, &jp->constraints[i]);
      if (!warm_ok) PredictFreeStates(jp->constraints[i], &g);
    }
    if (options.progress) {
      LOG(INFO) << "log " << i + 1 << "/" << logs.size() << " " << logs[i].path
                << ": " << logs[i].rows.size() << " rows, " << g.num_states()
                << " states";
    }
  }
  // The EKF carries the constant biases and scales too, and leaves its
  // estimate in their blocks (the last log's, here). With truths the states
  // come from the truth instead, and a filter that went astray on one log
  // must not hand its parameters on: they start from their priors.
  const bool truths = !logs.empty() && logs.front().has_truth;
  for (const SharedBlock& b : shared_blocks) {
    const double* v = jp->Data(b);
    bool finite = true;
    for (int k = 0; k < b.dim; ++k) finite &= std::isfinite(v[k]);
    if (!warm_ok && (truths || !finite)) reset(b);
  }
  for (int h : held) reset(shared_blocks[h]);  // as if the data said nothing
  *out = std::move(jp);
  return Status::Ok();
}

class ProgressCallback : public ceres::IterationCallback {
 public:
  ceres::CallbackReturnType operator()(
      const ceres::IterationSummary& s) override {
    LOG(INFO) << "iteration " << s.iteration << ": cost " << s.cost
              << ", change " << s.cost_change << ", max |gradient| "
              << s.gradient_max_norm << ", |step| " << s.step_norm
              << (s.step_is_successful ? "" : " (step rejected)");
    return ceres::SOLVER_CONTINUE;
  }
};

// Ceres from the starting point; its answer is then refined by MinimizeQr.
Status Solve(const CalibratorOptions& options, ceres::Problem* problem,
             ceres::Solver::Summary* summary) {
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.num_threads;
  solver.function_tolerance = 1e-12;
  solver.gradient_tolerance = 1e-12;
  solver.parameter_tolerance = 1e-12;
  solver.logging_type = ceres::SILENT;
  ProgressCallback progress;
  if (options.progress) solver.callbacks.push_back(&progress);
  ceres::Solve(solver, problem, summary);
  if (!std::isfinite(summary->final_cost)) {
    return Status::Error("calibration: the solver reached a non-finite cost");
  }
  if (summary->termination_type == ceres::FAILURE) {
    return Status::Error("calibration: the solver failed: " + summary->message);
  }
  if (options.progress) {
    LOG(INFO) << "Ceres: " << summary->iterations.size() - 1
              << " iterations, cost " << summary->initial_cost << " -> "
              << summary->final_cost << " ("
              << (summary->termination_type == ceres::CONVERGENCE
                      ? "converged"
                      : "not converged: " + summary->message)
              << ")";
  }
  return Status::Ok();
}

// The blocks of the linearisation: every log's estimated states (their free
// components) and random-walk biases in time order, then the shared blocks.
struct Layout {
  std::vector<FactorGraph::Block> blocks;
  std::vector<int> log;     // per block: its log, or -1 for shared blocks
  std::vector<int> shared;  // per block: index into the shared blocks, or -1
  // per block: the components its tangent space moves (all if empty)
  std::vector<std::vector<int>> free;
  std::unordered_map<const double*, int> index;
  std::unordered_map<std::string, int> by_label;
};

Layout MakeLayout(const std::vector<CalibrationLog>& logs, JointProblem* jp,
                  const std::vector<SharedBlock>& shared_blocks,
                  const std::vector<int>& active) {
  Layout layout;
  auto add = [&](FactorGraph::Block b, int log, int shared,
                 std::vector<int> free) {
    layout.index[b.data] = static_cast<int>(layout.blocks.size());
    layout.by_label[b.label] = static_cast<int>(layout.blocks.size());
    layout.blocks.push_back(std::move(b));
    layout.log.push_back(log);
    layout.shared.push_back(shared);
    layout.free.push_back(std::move(free));
  };
  for (size_t i = 0; i < jp->graphs.size(); ++i) {
    const FactorGraph& g = *jp->graphs[i];
    std::unordered_map<const double*, int> state_of;
    for (int k = 0; k < g.num_states(); ++k) state_of[g.state(k)] = k;
    for (FactorGraph::Block b : g.OrderedBlocks(/*include_constants=*/false)) {
      auto it = state_of.find(b.data);
      std::vector<int> free;
      if (it != state_of.end()) {
        b.size = jp->constraints[i].FreeSize(it->second, g.dim);
        if (b.size == 0) continue;  // given whole by the truth
        if (b.size < g.dim) free = jp->constraints[i].Free(it->second, g.dim);
      }
      b.label = logs[i].path + ": " + b.label;
      add(std::move(b), static_cast<int>(i), -1, std::move(free));
    }
  }
  for (int a : active) {
    const SharedBlock& s = shared_blocks[a];
    add({jp->Data(s), s.dim, s.name}, -1, a, {});
  }
  return layout;
}

// Linearises the residual blocks not in skip (robust losses applied, as in
// solver/linearization.h) over the layout's blocks. The Jacobians of a block
// with a SubsetManifold are Ceres's, in its tangent space: the free
// components' columns.
// col_sq and gradient, if given, receive each block's squared column norms
// and its part of the gradient J^T r.
Status LinearizeLayout(ceres::Problem& problem, const Layout& layout,
                       const std::unordered_set<ceres::ResidualBlockId>& skip,
                       BlockQr* qr,
                       std::vector<Eigen::VectorXd>* col_sq = nullptr,
                       std::vector<Eigen::VectorXd>* gradient = nullptr) {
  for (auto* v : {col_sq, gradient}) {
    if (v == nullptr) continue;
    v->resize(layout.blocks.size());
    for (size_t i = 0; i < layout.blocks.size(); ++i) {
      (*v)[i] = Eigen::VectorXd::Zero(layout.blocks[i].size);
    }
  }
  std::vector<ceres::ResidualBlockId> ids;
  problem.GetResidualBlocks(&ids);
  std::vector<double*> params;
  std::vector<Eigen::VectorXd> jac;
  std::vector<double*> jac_ptr;
  std::vector<int> which;
  std::vector<const double*> used;
  Eigen::VectorXd r;
  for (ceres::ResidualBlockId id : ids) {
    if (skip.count(id) != 0) continue;
    problem.GetParameterBlocksForResidualBlock(id, &params);
    const int m = problem.GetCostFunctionForResidualBlock(id)->num_residuals();
    r.resize(m);
    jac.resize(params.size());
    jac_ptr.assign(params.size(), nullptr);
    which.clear();
    used.clear();
    for (size_t p = 0; p < params.size(); ++p) {
      auto it = layout.index.find(params[p]);
      if (it == layout.index.end()) continue;
      jac[p].resize(m * layout.blocks[it->second].size);
      jac_ptr[p] = jac[p].data();
      which.push_back(it->second);
      used.push_back(jac_ptr[p]);
    }
    double cost = 0.0;
    if (!problem.EvaluateResidualBlock(id, /*apply_loss_function=*/true, &cost,
                                       r.data(), jac_ptr.data()) ||
        !r.allFinite()) {
      return Status::Error(
          "calibration: a residual is not finite at the solution");
    }
    for (size_t p = 0; p < params.size(); ++p) {
      if (jac_ptr[p] == nullptr) continue;
      const int b = layout.index.at(params[p]);
      if (!jac[p].allFinite()) {
        return Status::Error("calibration: a Jacobian is not finite at " +
                             layout.blocks[b].label);
      }
      const auto j = Eigen::Map<const RowMajorMatrix>(jac[p].data(), m,
                                                      layout.blocks[b].size);
      if (col_sq != nullptr) {
        (*col_sq)[b] += j.colwise().squaredNorm().transpose();
      }
      if (gradient != nullptr) (*gradient)[b] += j.transpose() * r;
    }
    qr->AddRows(which, used, r.data(), m);
  }
  return Status::Ok();
}

// Factorises; on failure *failed is the block the data leave undetermined
// (from BlockQr's message, which begins with the block's label).
Status FactorizeLayout(const Layout& layout, BlockQr* qr, int* failed) {
  std::vector<std::string> labels;
  for (const auto& b : layout.blocks) labels.push_back(b.label);
  *failed = -1;
  Status s = qr->Factorize(labels);
  if (s.ok()) return s;
  const std::string& msg = s.message();
  const size_t end = msg.find(" is not determined");
  if (end != std::string::npos) {
    auto it = layout.by_label.find(msg.substr(0, end));
    if (it != layout.by_label.end()) *failed = it->second;
  }
  return s;
}

// x += dx over the layout's blocks (tangent: the free components).
void AddStep(const Layout& layout, const Eigen::VectorXd& dx, double sign) {
  int o = 0;
  for (size_t i = 0; i < layout.blocks.size(); ++i) {
    const FactorGraph::Block& b = layout.blocks[i];
    for (int c = 0; c < b.size; ++c) {
      const int component = layout.free[i].empty() ? c : layout.free[i][c];
      b.data[component] += sign * dx[o + c];
    }
    o += b.size;
  }
}

double TotalCost(ceres::Problem& problem) {
  double cost = 0.0;
  if (!problem.Evaluate(ceres::Problem::EvaluateOptions(), &cost, nullptr,
                        nullptr, nullptr)) {
    return std::numeric_limits<double>::infinity();
  }
  return cost;
}

// Levenberg-Marquardt on the square-root information form: each step
// solves the QR of the whitened Jacobian stacked on sqrt(lambda) D (D the
// columns' norms), never the normal equations. States a few milliseconds
// apart (a range between two odometry rows) make J^T J too ill-conditioned
// for a Cholesky factorisation to give accurate steps; the QR keeps them.
//
// lambda follows the gain ratio rho = actual / predicted decrease
// (Nielsen's rule). The step solves (J^T J + lambda D^2) dx = -g, so the
// model predicts the decrease  -g.dx / 2 + lambda |D dx|^2 / 2. Converged
// when that is below kPredictedDecrease (in units of chi^2 / 2: a step of
// about 1e-3 standard deviations) plus 1e-12 of the cost, or when the cost
// fell by less than kStalledDecrease over the last kStalledIterations
// iterations: at an optimum on a kink (a speed |v| or a range through zero)
// the quadratic model never fits and the steps only crawl, by amounts of no
// statistical weight.
constexpr double kPredictedDecrease = 1e-6;
constexpr double kStalledDecrease = 1e-2;
constexpr int kStalledIterations = 10;

Status MinimizeQr(const CalibratorOptions& options, ceres::Problem& problem,
                  const Layout& layout, int* iterations, bool* converged,
                  double* final_cost) {
  const std::vector<int> sizes = BlockSizes(layout.blocks);
  double cost = TotalCost(problem);
  double lambda = 1e-9;
  double nu = 2.0;
  *converged = false;
  *iterations = 0;
  std::unique_ptr<BlockQr> qr;
  std::vector<Eigen::VectorXd> col_sq, gradient;
  std::vector<double> history;  // the cost at the start of each iteration
  std::string reason;
  for (int it = 0; it < options.max_iterations; ++it) {
    ++*iterations;
    history.push_back(cost);
    if (it >= kStalledIterations &&
        history[it - kStalledIterations] - cost < kStalledDecrease) {
      *converged = true;
      reason = "the cost no longer falls";
      break;
    }
    qr = std::make_unique<BlockQr>(sizes);
    // (The Jacobians only change after an accepted step, but BlockQr is
    // consumed by its factorisation: linearise again.)
    FGS_RETURN_IF_ERROR(
        LinearizeLayout(problem, layout, {}, qr.get(), &col_sq, &gradient));
    for (size_t i = 0; i < sizes.size(); ++i) {
      const int n = sizes[i];
      RowMajorMatrix d = RowMajorMatrix::Zero(n, n);
      for (int c = 0; c < n; ++c) {
        d(c, c) = std::sqrt(lambda * std::max(col_sq[i][c], 1e-30));
      }
      const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
      qr->AddRows({static_cast<int>(i)}, {d.data()}, zero.data(), n);
    }
    int failed = -1;
    const Status f = FactorizeLayout(layout, qr.get(), &failed);
    if (!f.ok()) return Status::Error("calibration: " + f.message());
    const Eigen::VectorXd dx = qr->Step();
    if (!dx.allFinite())
      return Status::Error("calibration: the step is not finite");
    double g_dx = 0.0, d_dx = 0.0;
    int o = 0;
    for (size_t i = 0; i < sizes.size(); ++i) {
      const Eigen::VectorXd step = dx.segment(o, sizes[i]);
      g_dx += gradient[i].dot(step);
      d_dx += (col_sq[i].array() * step.array().square()).sum();
      o += sizes[i];
    }
    const double predicted = -0.5 * g_dx + 0.5 * lambda * d_dx;
    AddStep(layout, dx, 1.0);
    const double trial = TotalCost(problem);
    if (predicted <= kPredictedDecrease + 1e-12 * cost) {
      // Converged; the last (tiny) step is kept unless it made things worse.
      if (!(trial <= cost)) {
        AddStep(layout, dx, -1.0);
      } else {
        cost = trial;
      }
      *converged = true;
      reason = "the predicted decrease is negligible";
      break;
    }
    const double rho = (cost - trial) / predicted;
    const bool accepted = std::isfinite(trial) && rho > 0.0;
    if (options.progress) {
      LOG(INFO) << "square-root iteration " << it + 1 << ": cost "
                << (accepted ? trial : cost) << ", predicted decrease "
                << predicted << ", gain ratio " << rho << ", lambda " << lambda
                << (accepted ? "" : " (step rejected)");
    }
    if (accepted) {
      cost = trial;
      lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
      lambda = std::max(lambda, 1e-15);
      nu = 2.0;
    } else {
      AddStep(layout, dx, -1.0);
      lambda *= nu;
      nu *= 2.0;
      if (lambda > 1e16)
        return Status::Error("calibration: no step lowers the cost");
    }
  }
  if (options.progress && *converged) {
    LOG(INFO) << "square-root iterations: converged after " << *iterations
              << ": " << reason;
  }
  *final_cost = cost;
  return Status::Ok();
}

// The results of one solve and its analysis.
struct Pass {
  std::unique_ptr<JointProblem> jp;
  int iterations = 0;
  bool converged = false;
  double final_cost = 0.0;
  // Per shared block: the covariance (empty if undetermined) with and
  // without the logs' first-state priors.
  std::vector<Eigen::MatrixXd> cov;
  std::vector<Eigen::MatrixXd> logs_cov;
  // Shared blocks the full problem does not determine (rank-deficient with
  // every prior), and those only the first-state priors determine.
  std::set<int> rank_deficient;
  std::set<int> rank_deficient_logs;
  std::vector<NoiseEstimate> noise;
};

// Per sensor over its rows: the residuals' scatter and leverage, then the new
// R (see the header).
Status EstimateNoise(const Setup& setup, JointProblem* jp, const Layout& layout,
                     const BlockSymmetricMatrix& sigma,
                     std::vector<NoiseEstimate>* noise) {
  const size_t num_sensors = setup.sensors.size();
  noise->assign(num_sensors, NoiseEstimate());
  struct Sums {
    Eigen::MatrixXd scatter;           // sum e e^T, sensor units
    Eigen::MatrixXd whitened_scatter;  // sum r r^T
    Eigen::MatrixXd leverage;          // sum J Sigma J^T, whitened
    double bridge = 0.0;               // sum B_i (1 - h_i), d = 1
  };
  std::vector<Sums> sums(num_sensors);
  for (size_t s = 0; s < num_sensors; ++s) {
    const int d = setup.sensors[s].type->dim;
    sums[s].scatter = sums[s].whitened_scatter = sums[s].leverage =
        Eigen::MatrixXd::Zero(d, d);
    (*noise)[s].sensor = setup.sensors[s].name;
    (*noise)[s].old_R = setup.sensors[s].R;
  }
  std::vector<double*> params;
  for (auto& graph : jp->graphs) {
    const FactorGraph& g = *graph;
    for (const MeasurementEntry& e : g.measurements) {
      const SensorSpec& spec = setup.sensors[e.sensor];
      const int m = spec.type->dim;
      const double dt =
          e.prev_state >= 0 ? g.times[e.state] - g.times[e.prev_state] : 0.0;
      const Eigen::MatrixXd cov = MeasurementCovariance(setup, spec, dt);
      Eigen::MatrixXd sqrt_info;
      if (!SqrtInformation(cov, &sqrt_info)) {
        return Status::Error("calibration: the noise of sensor '" + spec.name +
                             "' is not positive definite");
      }
      jp->problem.GetParameterBlocksForResidualBlock(e.id, &params);
      std::vector<Eigen::VectorXd> jac(params.size());
      std::vector<double*> jac_ptr(params.size(), nullptr);
      std::vector<int> which;
      std::vector<int> which_param;
      for (size_t p = 0; p < params.size(); ++p) {
        auto it = layout.index.find(params[p]);
        if (it == layout.index.end()) continue;
        jac[p].resize(m * layout.blocks[it->second].size);
        jac_ptr[p] = jac[p].data();
        which.push_back(it->second);
        which_param.push_back(static_cast<int>(p));
      }
      Eigen::VectorXd r(m);
      double c = 0.0;
      if (!jp->problem.EvaluateResidualBlock(e.id,
                                             /*apply_loss_function=*/false, &c,
                                             r.data(), jac_ptr.data()) ||
          !r.allFinite()) {
        return Status::Error(
            "calibration: a residual is not finite at the solution");
      }
      // J Sigma J^T over the blocks the row touches: every pair of them is
      // in the factor's pattern (they share this row), so in sigma's.
      Eigen::MatrixXd jsj = Eigen::MatrixXd::Zero(m, m);
      for (size_t a = 0; a < which.size(); ++a) {
        const int ia = which[a];
        const auto ja = Eigen::Map<const RowMajorMatrix>(
            jac[which_param[a]].data(), m, layout.blocks[ia].size);
        for (size_t b = 0; b < which.size(); ++b) {
          const int ib = which[b];
          const auto jb = Eigen::Map<const RowMajorMatrix>(
              jac[which_param[b]].data(), m, layout.blocks[ib].size);
          const Eigen::MatrixXd* block =
              ia >= ib ? sigma.Find(ia, ib) : sigma.Find(ib, ia);
          if (block == nullptr) {
            return Status::Error(
                "calibration: internal: a covariance block is not in the "
                "pattern");
          }
          if (ia >= ib) {
            jsj.noalias() += ja * (*block) * jb.transpose();
          } else {
            jsj.noalias() += ja * block->transpose() * jb.transpose();
          }
        }
      }
      NoiseEstimate& n = (*noise)[e.sensor];
      n.effective_parameters += jsj.trace();
      ++n.rows;
      // Back to the sensor's units: e = L^-1 r.
      const Eigen::MatrixXd l_inv =
          sqrt_info.triangularView<Eigen::Upper>().solve(
              Eigen::MatrixXd::Identity(m, m));
      const Eigen::VectorXd u = l_inv * r;
      Sums& sum = sums[e.sensor];
      sum.scatter += u * u.transpose();
      sum.whitened_scatter += r * r.transpose();
      sum.leverage += jsj;
      if (m == 1) {
        const double b = cov(0, 0) - spec.R(0, 0);  // the motion model's share
        sum.bridge += b * (1.0 - jsj(0, 0));
      }
    }
  }
  for (size_t s = 0; s < num_sensors; ++s) {
    NoiseEstimate& n = (*noise)[s];
    if (n.rows == 0) {
      n.note = "no rows";
      continue;
    }
    const Sums& sum = sums[s];
    n.residual_part = sum.scatter / n.rows;
    const int d = setup.sensors[s].type->dim;
    const double dof = n.rows * d - n.effective_parameters;
    n.new_R = n.old_R;
    if (!(dof > 0.5)) {
      n.note = "kept the setup's R: its rows are all spent on the estimate";
      continue;
    }
    Eigen::MatrixXd R;
    if (d == 1) {
      R = Eigen::MatrixXd::Constant(1, 1,
                                    (sum.scatter(0, 0) - sum.bridge) / dof);
    } else {
      // Whitened by the current R (no motion share for these types):
      // E[W] = I - H, so R_w = (I - H)^-1/2 W (I - H)^-1/2, back through L.
      const Eigen::MatrixXd W = sum.whitened_scatter / n.rows;
      const Eigen::MatrixXd H = sum.leverage / n.rows;
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(
          Eigen::MatrixXd::Identity(d, d) - H);
      if (eig.eigenvalues().minCoeff() <= 0.0) {
        n.note = "kept the setup's R: its rows are all spent on the estimate";
        continue;
      }
      const Eigen::MatrixXd root = eig.operatorInverseSqrt();
      const Eigen::MatrixXd Rw = root * W * root;
      Eigen::MatrixXd sqrt_info;
      if (!SqrtInformation(n.old_R, &sqrt_info)) continue;
      const Eigen::MatrixXd l_inv =
          sqrt_info.triangularView<Eigen::Upper>().solve(
              Eigen::MatrixXd::Identity(d, d));
      R = l_inv * Rw * l_inv.transpose();
    }
    R = 0.5 * (R + R.transpose());
    n.dof = dof;
    if (!IsSymmetricPositiveDefinite(R)) {
      n.new_R = n.old_R;
      n.note =
          "kept the setup's R: the residuals are no larger than the motion "
          "model's share of this integrated sensor's variance explains";
      continue;
    }
    n.new_R = R;
    n.updated = true;
  }
  return Status::Ok();
}

// The cost at the solution by factor kind: each sensor's rows, the motion
// factors, the first-state priors. A share far above half the residual count
// says that the model and the data disagree there.
void LogCostBreakdown(const Setup& setup, JointProblem& jp) {
  std::vector<double> cost(setup.sensors.size(), 0.0);
  std::vector<int> dims(setup.sensors.size(), 0);
  double motion = 0.0, prior = 0.0;
  int motion_dims = 0;
  auto eval = [&](ceres::ResidualBlockId id) {
    double c = 0.0;
    jp.problem.EvaluateResidualBlock(id, /*apply_loss_function=*/true, &c,
                                     nullptr, nullptr);
    return c;
  };
  for (const auto& g : jp.graphs) {
    for (const MeasurementEntry& e : g->measurements) {
      cost[e.sensor] += eval(e.id);
      dims[e.sensor] += setup.sensors[e.sensor].type->dim;
    }
    for (ceres::ResidualBlockId id : g->motion) {
      motion += eval(id);
      motion_dims +=
          jp.problem.GetCostFunctionForResidualBlock(id)->num_residuals();
    }
    prior += eval(g->prior);
  }
  std::string text =
      "cost by factor (cost / residuals; about 0.5 if the noise is right):";
  for (size_t s = 0; s < cost.size(); ++s) {
    if (dims[s] == 0) continue;
    text += " " + setup.sensors[s].name + " " + Num(cost[s]) + "/" +
            std::to_string(dims[s]);
  }
  text += ", motion " + Num(motion) + "/" + std::to_string(motion_dims) +
          ", first-state priors " + Num(prior);
  LOG(INFO) << text;
}

Status RunPass(const Setup& setup, const std::vector<CalibrationLog>& logs,
               const std::vector<SharedBlock>& shared_blocks,
               const std::set<int>& held, const JointProblem* warm,
               const CalibratorOptions& options, Pass* pass) {
  FGS_RETURN_IF_ERROR(BuildJointProblem(setup, logs, shared_blocks, held, warm,
                                        options, &pass->jp));
  JointProblem& jp = *pass->jp;
  ceres::Solver::Summary summary;
  FGS_RETURN_IF_ERROR(Solve(options, &jp.problem, &summary));
  std::vector<int> active;
  for (size_t b = 0; b < shared_blocks.size(); ++b) {
    if (held.count(static_cast<int>(b)) == 0 && jp.Added(shared_blocks[b])) {
      active.push_back(static_cast<int>(b));
    }
  }
  int qr_iterations = 0;
  bool converged = false;
  FGS_RETURN_IF_ERROR(MinimizeQr(
      options, jp.problem, MakeLayout(logs, &jp, shared_blocks, active),
      &qr_iterations, &converged, &pass->final_cost));
  pass->iterations =
      static_cast<int>(summary.iterations.size()) - 1 + qr_iterations;
  if (options.progress) LogCostBreakdown(setup, jp);
  pass->converged = converged;
  if (!converged && !options.allow_unconverged) {
    return Status::Error("calibration: the solver did not converge in " +
                         std::to_string(pass->iterations) +
                         " iterations; raise --max_iterations (or "
                         "--allow_unconverged writes the result anyway)");
  }
  if (!converged) {
    LOG(WARNING) << "the solver did not converge in " << pass->iterations
                 << " iterations";
  }
  if (options.progress) {
    LOG(INFO) << "solved: " << pass->iterations << " iterations, final cost "
              << pass->final_cost;
  }
  pass->cov.assign(shared_blocks.size(), Eigen::MatrixXd());
  pass->logs_cov.assign(shared_blocks.size(), Eigen::MatrixXd());

  // The posterior, every prior included. A shared block the problem does
  // not determine is left out (held at its value) and the rest refactorised.
  Layout layout;
  std::unique_ptr<BlockQr> qr;
  for (;;) {
    layout = MakeLayout(logs, &jp, shared_blocks, active);
    qr = std::make_unique<BlockQr>(BlockSizes(layout.blocks));
    FGS_RETURN_IF_ERROR(LinearizeLayout(jp.problem, layout, {}, qr.get()));
    int failed = -1;
    const Status s = FactorizeLayout(layout, qr.get(), &failed);
    if (s.ok()) break;
    if (failed < 0 || layout.shared[failed] < 0) {
      return Status::Error("calibration: covariance: " + s.message());
    }
    const int b = layout.shared[failed];
    pass->rank_deficient.insert(b);
    active.erase(std::find(active.begin(), active.end(), b));
  }
  const BlockSymmetricMatrix sigma = qr->ToLdlt().SelectedInverse();
  for (size_t i = 0; i < layout.blocks.size(); ++i) {
    if (layout.shared[i] >= 0) pass->cov[layout.shared[i]] = *sigma.Find(i, i);
  }
  if (options.estimate_noise) {
    FGS_RETURN_IF_ERROR(EstimateNoise(setup, &jp, layout, sigma, &pass->noise));
  }

  // What the logs alone determine: the same without each log's prior on its
  // first state. A log whose trajectory is then undetermined (no absolute
  // sensor, no truth) gets its prior back: the test is then as strict as
  // its data allow.
  std::unordered_set<ceres::ResidualBlockId> skip;
  for (const auto& g : jp.graphs) skip.insert(g->prior);
  for (;;) {
    Layout logs_layout = MakeLayout(logs, &jp, shared_blocks, active);
    BlockQr logs_qr(BlockSizes(logs_layout.blocks));
    FGS_RETURN_IF_ERROR(
        LinearizeLayout(jp.problem, logs_layout, skip, &logs_qr));
    int failed = -1;
    const Status s = FactorizeLayout(logs_layout, &logs_qr, &failed);
    if (s.ok()) {
      const BlockSymmetricMatrix logs_sigma =
          logs_qr.ToLdlt().SelectedInverse();
      for (size_t i = 0; i < logs_layout.blocks.size(); ++i) {
        if (logs_layout.shared[i] >= 0) {
          pass->logs_cov[logs_layout.shared[i]] = *logs_sigma.Find(i, i);
        }
      }
      break;
    }
    if (failed >= 0 && logs_layout.shared[failed] >= 0) {
      const int b = logs_layout.shared[failed];
      pass->rank_deficient_logs.insert(b);
      active.erase(std::find(active.begin(), active.end(), b));
      continue;
    }
    if (failed >= 0 && logs_layout.log[failed] >= 0 &&
        skip.erase(jp.graphs[logs_layout.log[failed]]->prior) > 0) {
      continue;
    }
    return Status::Error("calibration: observability: " + s.message());
  }
  return Status::Ok();
}

std::string Join(const std::vector<std::string>& parts,
                 const std::string& sep) {
  std::string out;
  for (const std::string& p : parts) out += (out.empty() ? "" : sep) + p;
  return out;
}

}  // namespace

Status LoadCalibrationLogs(const Setup& setup,
                           const std::vector<std::string>& log_paths,
                           const std::vector<std::string>& truth_paths,
                           std::vector<CalibrationLog>* logs) {
  logs->clear();
  if (log_paths.empty())
    return Status::Error("no logs given (--logs a.csv,b.csv,...)");
  if (!truth_paths.empty() && truth_paths.size() != log_paths.size()) {
    return Status::Error(
        "--truths names " + std::to_string(truth_paths.size()) +
        " file(s) but --logs names " + std::to_string(log_paths.size()) +
        ": give one truth per log, in the same order");
  }
  for (size_t i = 0; i < log_paths.size(); ++i) {
    CalibrationLog log;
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
    LOG(INFO) << "loaded " << log.path << ": " << log.rows.size() << " rows"
              << truth_note;
    logs->push_back(std::move(log));
  }
  return Status::Ok();
}

Status CheckCalibrationTargets(const Setup& setup) {
  const std::vector<SharedBlock> shared_blocks = FindSharedBlocks(setup);
  bool any_target = false;
  for (const SharedBlock& b : shared_blocks) any_target |= b.target;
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

  Setup work = setup;
  std::set<int> held;
  std::unique_ptr<Pass> pass;
  double previous_change = 0.0;
  for (int round = 0;;) {
    auto next = std::make_unique<Pass>();
    FGS_RETURN_IF_ERROR(RunPass(work, logs, shared_blocks, held,
                                pass ? pass->jp.get() : nullptr, options,
                                next.get()));
    result->iterations += next->iterations;
    ++result->solves;
    pass = std::move(next);
    // Unobservable parameters are held at their prior value and the others
    // solved again: the first solve's answer lay anywhere along the
    // unobservable direction.
    std::set<int> fresh;
    for (int b : pass->rank_deficient) {
      if (held.insert(b).second) fresh.insert(b);
    }
    if (!fresh.empty()) {
      if (!options.allow_unobservable) break;  // fails below, naming them
      LOG(WARNING) << "holding " << fresh.size()
                   << " unobservable parameter(s) at their prior value and "
                      "solving again";
      continue;
    }
    if (!options.estimate_noise) break;
    ++round;
    result->noise_rounds = round;
    double change = 0.0;
    for (size_t s = 0; s < work.sensors.size(); ++s) {
      const NoiseEstimate& n = pass->noise[s];
      if (!n.updated) continue;
      const Eigen::VectorXd a = work.sensors[s].R.diagonal().cwiseSqrt();
      const Eigen::VectorXd b = n.new_R.diagonal().cwiseSqrt();
      // In units of the std's own relative uncertainty sqrt(1 / (2 dof)).
      const double uncertainty = std::sqrt(1.0 / (2.0 * n.dof));
      change =
          std::max(change, ((b - a).cwiseAbs().cwiseQuotient(a)).maxCoeff() /
                               uncertainty);
      work.sensors[s].R = n.new_R;
    }
    // The rounds converge geometrically; what is still to come is about
    // change rho / (1 - rho), rho the ratio of the last two changes.
    const double rho =
        previous_change > 0.0 ? std::min(change / previous_change, 0.95) : 0.5;
    const double remaining = change * rho / (1.0 - rho);
    previous_change = change;
    if (options.progress) {
      LOG(INFO) << "noise round " << round << ": largest change of a noise std "
                << Num(change) << " of its uncertainty (still to come: about "
                << Num(remaining) << ")";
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
  result->final_cost = pass->final_cost;
  result->converged = pass->converged;
  for (const auto& g : jp.graphs) result->num_states += g->num_states();
  for (const CalibrationLog& log : logs)
    result->num_rows += static_cast<int>(log.rows.size());
  result->gated_per_sensor.assign(setup.sensors.size(), 0);
  for (size_t i = 0; i < jp.gated.size(); ++i) {
    for (size_t k = 0; k < jp.gated[i].size(); ++k) {
      CalibrationResult::GatedRow row;
      row.log = static_cast<int>(i);
      row.row = jp.gated_rows[i][k];
      row.line = logs[i].rows[row.row].line;
      row.sensor = logs[i].rows[row.row].sensor;
      row.nis = jp.gated[i][k].nis;
      row.threshold = jp.gated[i][k].threshold;
      result->gated.push_back(row);
      ++result->gated_per_sensor[row.sensor];
    }
  }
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
    if (!jp.Added(b)) {
      c.observable = false;
      c.why = "no log has rows of it";
    } else if (held.count(static_cast<int>(i)) > 0) {
      c.observable = false;
      c.why =
          "the logs do not determine it (it has no prior and the problem "
          "is rank-deficient in it)";
    } else if (pass->rank_deficient_logs.count(static_cast<int>(i)) > 0) {
      c.observable = false;
      c.why =
          "only the setup's prior on the first state determines it, not "
          "the logs (no prior of its own; the problem without the "
          "first-state priors is rank-deficient in it)";
    } else if (p.has_prior && c.logs_std.size() == b.dim) {
      for (int k = 0; k < b.dim; ++k) {
        const double prior_std = std::sqrt(p.prior_cov(k, k));
        const double ratio = c.logs_std[k] / prior_std;
        if (ratio > kUnobservableStdRatio) {
          c.observable = false;
          c.why =
              "the logs hardly determine it: its std from the logs, " +
              Num(c.logs_std[k]) + ", is " + Num(ratio) + " of its prior std " +
              Num(prior_std) +
              (b.dim > 1 ? " (component " + std::to_string(k + 1) + ")" : "") +
              ", above " + Num(kUnobservableStdRatio);
          break;
        }
      }
    }
    if (!c.observable) {
      result->unobservable.push_back(c.name + " is not observable: " + c.why);
    }
    // A prior-data conflict: the estimate far out in its prior's tail says
    // that the prior, or the model, does not fit the data.
    if (c.observable && p.has_prior && c.cov.size() > 0) {
      for (int k = 0; k < b.dim; ++k) {
        const double z =
            std::abs(c.value[k] - p.value[k]) / std::sqrt(p.prior_cov(k, k));
        if (z > kPriorConflict) {
          LOG(WARNING) << c.name << " is " << Num(z)
                       << " prior std from its prior mean"
                       << (b.dim > 1
                               ? " (component " + std::to_string(k + 1) + ")"
                               : "")
                       << ": the prior, or the model, disagrees with the data";
          break;
        }
      }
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
