#include "problems/factor_graph.h"

#include <algorithm>

#include "ceres/loss_function.h"
#include "factors/ct_motion_factor.h"
#include "factors/cv_motion_factor.h"
#include "factors/linear_factor.h"
#include "factors/whitening.h"
#include "glog/logging.h"
#include "problems/output_file.h"

namespace fgs {
namespace {

std::vector<bool> StateAngleMask(StateType type) {
  std::vector<bool> mask(StateDim(type));
  for (int i = 0; i < StateDim(type); ++i) mask[i] = StateIsAngle(type, i);
  return mask;
}

}  // namespace

ceres::Problem::Options FactorGraphProblemOptions() {
  ceres::Problem::Options options;
  options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  options.loss_function_ownership = ceres::TAKE_OWNERSHIP;
  // Blocks and costs are made here, consistently; the checks cost time on
  // large logs and guard only against programming errors.
  options.disable_all_safety_checks = true;
  return options;
}

FactorGraph::FactorGraph()
    : problem(std::make_unique<ceres::Problem>(FactorGraphProblemOptions())) {}

SharedParameters::SharedParameters(const Setup& setup)
    : bias(setup.sensors.size()),
      scale(setup.sensors.size(), 0.0),
      bias_added(setup.sensors.size(), false),
      scale_added(setup.sensors.size(), false) {
  for (size_t s = 0; s < setup.sensors.size(); ++s) {
    const SensorSpec& spec = setup.sensors[s];
    if (spec.bias.model == ParameterModel::kConstant) {
      bias[s].assign(spec.bias.value.data(),
                     spec.bias.value.data() + spec.bias.value.size());
    }
    if (spec.scale.enabled()) scale[s] = spec.scale.value[0];
  }
}

std::vector<FactorGraph::Block> FactorGraph::OrderedBlocks(
    bool include_constants) const {
  std::vector<Block> blocks;
  blocks.reserve(times.size() + 4);
  // Random-walk bias blocks, bucketed by the state they sit at.
  std::vector<std::vector<Block>> walks(times.size());
  std::vector<Block> constants;
  for (size_t s = 0; s < sensors.size(); ++s) {
    const SensorBlocks& b = sensors[s];
    auto* self = const_cast<FactorGraph*>(this);
    if (b.bias_model == ParameterModel::kRandomWalk) {
      for (int j = 0; j < b.num_bias_blocks(); ++j) {
        walks[b.bias_state[j]].push_back(
            {self->sensors[s].bias(j), b.bias_dim,
             "bias " + b.name + " at t=" + FormatDouble(b.bias_times[j])});
      }
    } else if (b.bias_model == ParameterModel::kConstant && b.bias_estimated &&
               include_constants) {
      constants.push_back(
          {self->sensors[s].bias(0), b.bias_dim, "bias " + b.name});
    }
    if (b.has_scale && b.scale_estimated && include_constants) {
      constants.push_back(
          {self->sensors[s].scale_block(), 1, "scale " + b.name});
    }
  }
  for (size_t k = 0; k < times.size(); ++k) {
    blocks.push_back({const_cast<double*>(state(static_cast<int>(k))), dim,
                      "state at t=" + FormatDouble(times[k])});
    for (Block& w : walks[k]) blocks.push_back(std::move(w));
  }
  for (Block& c : constants) blocks.push_back(std::move(c));
  return blocks;
}

Eigen::MatrixXd MeasurementCovariance(const Setup& setup,
                                      const SensorSpec& sensor, double dt) {
  Eigen::MatrixXd R = sensor.R;
  if (std::string(sensor.type->name) == "distance") {
    R(0, 0) += setup.AlongTrackQ() * dt * dt * dt / 12.0;
  }
  return R;
}

ceres::CostFunction* MakeMeasurementCost(const Setup& setup,
                                         const Measurement& m, double dt) {
  const SensorSpec& s = setup.sensors[m.sensor];
  // The square-root information depends on the row only through its
  // covariance (dt enters only for distance rows), so the last few are kept:
  // a log's rows then cost no Cholesky factorisation each (half of building
  // a graph). Equal covariances give the identical factor.
  thread_local std::vector<std::pair<Eigen::MatrixXd, Eigen::MatrixXd>>
      sqrt_info_cache;
  const Eigen::MatrixXd cov = MeasurementCovariance(setup, s, dt);
  const Eigen::MatrixXd* cached = nullptr;
  for (const auto& [c, l] : sqrt_info_cache) {
    if (c.rows() == cov.rows() && c.cols() == cov.cols() && c == cov) {
      cached = &l;
      break;
    }
  }
  if (cached == nullptr) {
    Eigen::MatrixXd l;
    CHECK(SqrtInformation(cov, &l));
    if (sqrt_info_cache.size() >= 16) {
      sqrt_info_cache.erase(sqrt_info_cache.begin());
    }
    sqrt_info_cache.emplace_back(cov, std::move(l));
    cached = &sqrt_info_cache.back().second;
  }
  const Eigen::MatrixXd& sqrt_info = *cached;
  SensorContext context;
  context.position[0] = s.position[0];
  context.position[1] = s.position[1];
  context.dt = dt;
  return s.type->create(setup.state, m.y, sqrt_info, context, s.bias.enabled(),
                        s.scale.enabled());
}

ceres::CostFunction* MakeMotionCost(const Setup& setup, double dt) {
  if (setup.state == StateType::kCv) return CvMotionFactor::Create(dt, setup.q);
  return CtMotionFactor::Create(dt, setup.q_speed, setup.q_turn_rate);
}

ceres::LossFunction* MakeLoss(const LossSpec& loss) {
  const double a = loss.scale;
  if (loss.type == "huber") return new ceres::HuberLoss(a);
  if (loss.type == "cauchy") return new ceres::CauchyLoss(a);
  if (loss.type == "soft_l1") return new ceres::SoftLOneLoss(a);
  if (loss.type == "arctan") return new ceres::ArctanLoss(a);
  if (loss.type == "tukey") return new ceres::TukeyLoss(a);
  return nullptr;
}

Status BuildFactorGraph(const Setup& setup,
                        const std::vector<Measurement>& rows,
                        const std::string& log_path, FactorGraph* graph) {
  return BuildFactorGraph(setup, rows, log_path, FactorGraphOptions(), graph);
}

Status BuildFactorGraph(const Setup& setup,
                        const std::vector<Measurement>& rows,
                        const std::string& log_path,
                        const FactorGraphOptions& options, FactorGraph* graph) {
  if (options.problem != nullptr) {
    ProblemDeleter borrowed;
    borrowed.owned = false;
    graph->problem = std::unique_ptr<ceres::Problem, ProblemDeleter>(
        options.problem, borrowed);
  }
  // Gated rows are removed from the problem after the initial-guess filter
  // (solver/gating.h): a problem of the graph's own is then made with fast
  // removal (else each removal scans the whole problem). Only then: fast
  // removal keeps a residual set per parameter block.
  bool gated = false;
  for (const SensorSpec& s : setup.sensors) gated = gated || s.gate > 0.0;
  if (gated && options.problem == nullptr &&
      graph->problem->NumResidualBlocks() == 0 &&
      graph->problem->NumParameterBlocks() == 0) {
    ceres::Problem::Options problem_options = FactorGraphProblemOptions();
    problem_options.enable_fast_removal = true;
    graph->problem = std::make_unique<ceres::Problem>(problem_options);
  }
  ceres::Problem& problem = *graph->problem;
  SharedParameters* shared = options.shared;
  graph->state_type = setup.state;
  graph->dim = setup.state_dim();
  const int n = graph->dim;

  // States: the prior's time, then every distinct row (and extra) time.
  std::vector<double> extra;
  for (double t : options.extra_times) {
    if (t > setup.prior_t) extra.push_back(t);
  }
  std::sort(extra.begin(), extra.end());
  size_t next_extra = 0;
  graph->times.assign(1, setup.prior_t);
  std::vector<int> row_state(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    for (; next_extra < extra.size() && extra[next_extra] < rows[i].t;
         ++next_extra) {
      if (extra[next_extra] > graph->times.back()) {
        graph->times.push_back(extra[next_extra]);
      }
    }
    if (rows[i].t > graph->times.back()) graph->times.push_back(rows[i].t);
    row_state[i] = graph->num_states() - 1;
  }
  for (; next_extra < extra.size(); ++next_extra) {
    if (extra[next_extra] > graph->times.back()) {
      graph->times.push_back(extra[next_extra]);
    }
  }
  const int num_states = graph->num_states();
  graph->states.resize(static_cast<size_t>(num_states) * n);
  for (int k = 0; k < num_states; ++k) {
    Eigen::Map<Eigen::VectorXd>(graph->state(k), n) = setup.prior_mean;
  }

  // Bias and scale blocks.
  // A sensor without rows has no bias or scale blocks: nothing would
  // determine them.
  std::vector<int> rows_per_sensor(setup.sensors.size(), 0);
  for (const Measurement& m : rows) ++rows_per_sensor[m.sensor];
  graph->sensors.assign(setup.sensors.size(), SensorBlocks());
  for (size_t s = 0; s < setup.sensors.size(); ++s) {
    const SensorSpec& spec = setup.sensors[s];
    SensorBlocks& b = graph->sensors[s];
    b.name = spec.name;
    b.gate = spec.gate;
    if (rows_per_sensor[s] == 0) continue;
    b.bias_model = spec.bias.model;
    b.bias_dim = spec.bias.enabled() ? spec.type->dim : 0;
    b.bias_estimated = spec.bias.estimated();
    if (spec.bias.model == ParameterModel::kConstant) {
      b.bias_times.assign(1, setup.prior_t);
      b.bias_state.assign(1, 0);
    }
    b.has_scale = spec.scale.enabled();
    b.scale_estimated = spec.scale.estimated();
    if (b.has_scale) b.scale = spec.scale.value[0];
    if (shared != nullptr) {
      if (b.bias_model == ParameterModel::kConstant) {
        b.shared_bias = shared->bias[s].data();
      }
      if (b.has_scale) b.shared_scale = &shared->scale[s];
    }
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    SensorBlocks& b = graph->sensors[rows[i].sensor];
    if (b.bias_model == ParameterModel::kRandomWalk &&
        (b.bias_times.empty() || rows[i].t > b.bias_times.back())) {
      b.bias_times.push_back(rows[i].t);
      b.bias_state.push_back(row_state[i]);
    }
  }
  for (size_t s = 0; s < setup.sensors.size(); ++s) {
    SensorBlocks& b = graph->sensors[s];
    const ParameterSpec& bias = setup.sensors[s].bias;
    if (b.shared_bias != nullptr) continue;
    b.bias_values.resize(b.bias_times.size() * b.bias_dim);
    for (int j = 0; j < b.num_bias_blocks(); ++j) {
      Eigen::Map<Eigen::VectorXd>(b.bias(j), b.bias_dim) = bias.value;
    }
  }

  // Parameter blocks, in time order.
  for (int k = 0; k < num_states; ++k)
    problem.AddParameterBlock(graph->state(k), n);
  for (size_t s = 0; s < setup.sensors.size(); ++s) {
    SensorBlocks& b = graph->sensors[s];
    const SensorSpec& spec = setup.sensors[s];
    // A shared block, and its prior, enter the problem once.
    const bool add_bias = b.shared_bias == nullptr || !shared->bias_added[s];
    const bool add_scale = b.shared_scale == nullptr || !shared->scale_added[s];
    if (b.shared_bias != nullptr && b.num_bias_blocks() > 0) {
      shared->bias_added[s] = true;
    }
    if (b.shared_scale != nullptr) shared->scale_added[s] = true;
    for (int j = 0; j < b.num_bias_blocks() && add_bias; ++j) {
      problem.AddParameterBlock(b.bias(j), b.bias_dim);
    }
    if (b.bias_model == ParameterModel::kConstant && add_bias) {
      if (!b.bias_estimated) {
        problem.SetParameterBlockConstant(b.bias(0));
      } else if (spec.bias.has_prior) {
        problem.AddResidualBlock(
            MakeGaussianPrior(spec.bias.value, spec.bias.prior_cov), nullptr,
            b.bias(0));
      }
    } else if (b.bias_model == ParameterModel::kRandomWalk &&
               b.num_bias_blocks() > 0) {
      if (spec.bias.has_prior) {
        problem.AddResidualBlock(
            MakeGaussianPrior(spec.bias.value, spec.bias.prior_cov), nullptr,
            b.bias(0));
      }
      for (int j = 1; j < b.num_bias_blocks(); ++j) {
        problem.AddResidualBlock(
            MakeRandomWalkFactor(spec.bias.q,
                                 b.bias_times[j] - b.bias_times[j - 1]),
            nullptr, b.bias(j - 1), b.bias(j));
      }
    }
    if (b.has_scale && add_scale) {
      problem.AddParameterBlock(b.scale_block(), 1);
      if (!b.scale_estimated) {
        problem.SetParameterBlockConstant(b.scale_block());
      } else if (spec.scale.has_prior) {
        problem.AddResidualBlock(
            MakeGaussianPrior(spec.scale.value, spec.scale.prior_cov), nullptr,
            b.scale_block());
      }
    }
  }

  // Prior and motion.
  graph->prior = problem.AddResidualBlock(
      MakeGaussianPrior(setup.prior_mean, setup.prior_cov,
                        StateAngleMask(setup.state)),
      nullptr, graph->state(0));
  graph->motion.clear();
  graph->motion_costs.clear();
  for (int k = 0; k + 1 < num_states; ++k) {
    ceres::CostFunction* cost =
        MakeMotionCost(setup, graph->times[k + 1] - graph->times[k]);
    graph->motion_costs.push_back(cost);
    graph->motion.push_back(problem.AddResidualBlock(
        cost, nullptr, graph->state(k), graph->state(k + 1)));
  }

  // Measurements.
  // Each sensor's loss is made at its first row, so that the problem owns
  // every loss made, also when a row below is an error.
  std::vector<ceres::LossFunction*> losses(setup.sensors.size(), nullptr);
  std::vector<int> last_state(setup.sensors.size(), 0);  // integrated types
  std::vector<int> walk_index(setup.sensors.size(), -1);
  graph->measurements.clear();
  graph->measurements.reserve(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    const Measurement& m = rows[i];
    const SensorSpec& spec = setup.sensors[m.sensor];
    SensorBlocks& b = graph->sensors[m.sensor];
    MeasurementEntry e;
    e.row = static_cast<int>(i);
    e.sensor = m.sensor;
    e.state = row_state[i];
    double dt = 0.0;
    if (spec.type->num_states == 2) {
      e.prev_state = last_state[m.sensor];
      if (e.prev_state == e.state) {
        return Status::AtLine(
            log_path, m.line,
            "sensor '" + spec.name + "' (" + spec.type->name +
                ") measures over the interval since its previous row (or the "
                "prior's time), and this row's interval is empty");
      }
      dt = graph->times[e.state] - graph->times[e.prev_state];
      last_state[m.sensor] = e.state;
      e.blocks.push_back(graph->state(e.prev_state));
    }
    e.blocks.push_back(graph->state(e.state));
    if (b.bias_model == ParameterModel::kConstant) {
      e.bias_block = 0;
    } else if (b.bias_model == ParameterModel::kRandomWalk) {
      int& j = walk_index[m.sensor];
      while (j + 1 < b.num_bias_blocks() && b.bias_times[j + 1] <= m.t) ++j;
      e.bias_block = j;
    }
    if (e.bias_block >= 0) e.blocks.push_back(b.bias(e.bias_block));
    if (b.has_scale) e.blocks.push_back(b.scale_block());
    ceres::CostFunction* cost = MakeMeasurementCost(setup, m, dt);
    e.cost = cost;
    if (losses[m.sensor] == nullptr) {
      losses[m.sensor] = MakeLoss(spec.loss);
    }
    e.id = problem.AddResidualBlock(cost, losses[m.sensor], e.blocks);
    graph->measurements.push_back(std::move(e));
  }
  return Status::Ok();
}

}  // namespace fgs
