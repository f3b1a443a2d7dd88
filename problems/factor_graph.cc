#include "problems/factor_graph.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <set>

#include "ceres/loss_function.h"
#include "factors/linear_factor.h"
#include "factors/random_walk_cost.h"
#include "factors/whitening.h"
#include "glog/logging.h"
#include "problems/output_file.h"

namespace fgs {
namespace {

uint32_t Mask(const MotionModelInfo& motion) {
  uint32_t mask = 0;
  for (int i = 0; i < motion.dim; ++i) {
    if (motion.IsAngle(i)) mask |= 1u << i;
  }
  return mask;
}

}  // namespace

double ShareTolerance(const Setup& setup, const SensorSpec& sensor) {
  const double floor = setup.time_resolution;
  const MotionModelInfo& motion = *setup.motion;
  const Observes what = sensor.type->observes;
  if (!motion.share_nearby_rows || what == Observes::kOther) return floor;
  // An integrated type measures over the interval since its previous row:
  // sharing that row's state would empty the interval (an error), so its
  // rows share a state only within the time resolution.
  if (sensor.type->num_states == 2) return floor;
  const double allowed =
      kShareNoiseFraction * std::sqrt(sensor.R.diagonal().minCoeff());
  auto process = [&](double dt) {
    return motion.process_std(setup.motion_noise.data(), what, dt);
  };
  if (!(process(floor) < allowed)) return floor;
  if (process(kMaxShareTolerance) <= allowed) return kMaxShareTolerance;
  double lo = floor, hi = kMaxShareTolerance;  // process(lo) < allowed
  for (int it = 0; it < 60; ++it) {
    const double mid = std::sqrt(lo * hi);
    (process(mid) <= allowed ? lo : hi) = mid;
  }
  return lo;
}

namespace {

// The state times, and each row's state (file header): the prior's time and
// the extra times are states; then the rows whose tolerance is the time
// resolution: a row within it of one of those shares it, the others start
// a state at their time unless they lie within it after the last row that
// did; then the rows of each larger tolerance, in ascending order: a row
// within its tolerance of a state shares the nearest, else it starts one.
void ChooseStates(const Setup& setup, const std::vector<Measurement>& rows,
                  std::vector<double> extra, std::vector<double>* times,
                  std::vector<int>* row_state) {
  const double resolution = setup.time_resolution;
  std::vector<double> tolerance(setup.sensors.size());
  for (size_t s = 0; s < setup.sensors.size(); ++s) {
    tolerance[s] = ShareTolerance(setup, setup.sensors[s]);
  }
  std::vector<double> anchors(1, setup.prior_t);
  std::sort(extra.begin(), extra.end());
  for (double t : extra) {
    if (t - anchors.back() > resolution) anchors.push_back(t);
  }
  std::vector<double> row_time(rows.size());
  std::vector<double> made;   // states started by rows
  std::vector<size_t> later;  // rows of larger tolerances
  for (size_t i = 0; i < rows.size(); ++i) {
    if (tolerance[rows[i].sensor] > resolution) {
      later.push_back(i);
      continue;
    }
    const double t = rows[i].t;
    auto it = std::lower_bound(anchors.begin(), anchors.end(), t);
    double nearest = it == anchors.end() ? anchors.back() : *it;
    if (it != anchors.begin() &&
        std::abs(*(it - 1) - t) < std::abs(nearest - t))
      nearest = *(it - 1);
    if (std::abs(nearest - t) <= resolution) {
      row_time[i] = nearest;
    } else if (!made.empty() && t - made.back() <= resolution) {
      row_time[i] = made.back();
    } else {
      made.push_back(t);
      row_time[i] = t;
    }
  }
  std::set<double> states(anchors.begin(), anchors.end());
  states.insert(made.begin(), made.end());
  std::stable_sort(later.begin(), later.end(), [&](size_t a, size_t b) {
    return tolerance[rows[a].sensor] < tolerance[rows[b].sensor];
  });
  for (size_t i : later) {
    const double t = rows[i].t;
    auto it = states.lower_bound(t);
    double nearest = it == states.end() ? *states.rbegin() : *it;
    if (it != states.begin() &&
        std::abs(*std::prev(it) - t) < std::abs(nearest - t)) {
      nearest = *std::prev(it);
    }
    if (std::abs(nearest - t) <= tolerance[rows[i].sensor]) {
      row_time[i] = nearest;
    } else {
      states.insert(t);
      row_time[i] = t;
    }
  }
  times->assign(states.begin(), states.end());
  row_state->resize(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    (*row_state)[i] = static_cast<int>(
        std::lower_bound(times->begin(), times->end(), row_time[i]) -
        times->begin());
  }
}

}  // namespace

FactorGraph::FactorGraph() = default;

SharedParameters::SharedParameters(const Setup& setup)
    : bias(setup.sensors.size()),
      scale(setup.sensors.size(), 0.0),
      bias_block(setup.sensors.size(), -1),
      scale_block(setup.sensors.size(), -1) {
  for (size_t s = 0; s < setup.sensors.size(); ++s) {
    const SensorSpec& spec = setup.sensors[s];
    if (spec.bias.model == ParameterModel::kConstant) {
      bias[s].assign(spec.bias.value.data(),
                     spec.bias.value.data() + spec.bias.value.size());
    }
    if (spec.scale.enabled()) scale[s] = spec.scale.value[0];
  }
}

int AddSharedBlock(const Setup& setup, int sensor, bool is_scale, int source,
                   SharedParameters* shared, LeastSquares* problem) {
  int& block =
      is_scale ? shared->scale_block[sensor] : shared->bias_block[sensor];
  if (block >= 0) return block;
  const SensorSpec& spec = setup.sensors[sensor];
  const ParameterSpec& p = is_scale ? spec.scale : spec.bias;
  ParameterBlock tag;
  tag.kind = is_scale ? BlockKind::kScale : BlockKind::kBias;
  tag.sensor = sensor;
  tag.t = setup.prior_t;
  tag.source = source;
  tag.constant = !p.estimated();
  if (!is_scale) tag.angles = BiasAngleMask(spec);
  block = problem->AddParameterBlock(
      is_scale ? &shared->scale[sensor] : shared->bias[sensor].data(),
      is_scale ? 1 : spec.type->dim, tag);
  if (p.estimated() && p.has_prior) {
    ResidualBlock r;
    r.kind = ResidualKind::kParameterPrior;
    r.sensor = sensor;
    r.source = source;
    problem->AddResidualBlock(MakeGaussianPrior(p.value, p.prior_cov), nullptr,
                              {block}, r);
  }
  return block;
}

void FactorGraph::MoveInto(LeastSquares* into, int first_own) {
  int block_offset = 0, residual_offset = 0;
  into->Append(problem, first_own, &block_offset, &residual_offset);
  auto block = [&](int* b) {
    if (*b >= first_own) *b += block_offset;
  };
  for (int& b : state_block) block(&b);
  for (SensorBlocks& s : sensors) {
    for (int& b : s.bias_block) block(&b);
    if (s.scale_block >= 0) block(&s.scale_block);
  }
  for (MeasurementEntry& m : measurements) {
    if (m.residual >= 0) m.residual += residual_offset;
  }
  for (int& r : motion_residuals) r += residual_offset;
  if (prior >= 0) prior += residual_offset;
  problem = into;
  owned_problem.reset();
}

std::vector<int> FactorGraph::OrderedBlocks(bool include_constants) const {
  std::vector<int> blocks;
  blocks.reserve(times.size() + 4);
  std::vector<std::vector<int>> walks(times.size());
  std::vector<int> constants;
  auto moves = [&](int b) {
    return b >= 0 && problem->parameter(b).TangentSize() > 0;
  };
  for (const SensorBlocks& b : sensors) {
    if (b.bias_model == ParameterModel::kRandomWalk) {
      for (int j = 0; j < b.num_bias_blocks(); ++j) {
        if (moves(b.bias_block[j])) {
          walks[b.bias_state[j]].push_back(b.bias_block[j]);
        }
      }
    } else if (b.bias_model == ParameterModel::kConstant && include_constants &&
               b.num_bias_blocks() > 0 && moves(b.bias_block[0])) {
      constants.push_back(b.bias_block[0]);
    }
    if (b.has_scale && include_constants && moves(b.scale_block)) {
      constants.push_back(b.scale_block);
    }
  }
  for (size_t k = 0; k < times.size(); ++k) {
    if (moves(state_block[k])) blocks.push_back(state_block[k]);
    blocks.insert(blocks.end(), walks[k].begin(), walks[k].end());
  }
  blocks.insert(blocks.end(), constants.begin(), constants.end());
  return blocks;
}

Eigen::MatrixXd MeasurementCovariance(const Setup& setup,
                                      const SensorSpec& sensor, double dt) {
  Eigen::MatrixXd R = sensor.R;
  if (sensor.type->integral == Integral::kSpeed) {
    // The speed bridge's spread over the interval.
    R(0, 0) += setup.AlongTrackQ() * dt * dt * dt / 12.0;
  }
  return R;
}

uint32_t BiasAngleMask(const SensorSpec& sensor) {
  uint32_t mask = 0;
  if (sensor.type->integrated) return mask;  // a rate
  for (int i = 0; i < sensor.type->dim; ++i) {
    if (sensor.type->is_angle[i]) mask |= 1u << i;
  }
  return mask;
}

ceres::CostFunction* MakeMeasurementCost(const Setup& setup,
                                         const Measurement& m, double dt,
                                         const double offset[2]) {
  const SensorSpec& s = setup.sensors[m.sensor];
  // The square-root information depends on the row only through its
  // covariance (dt enters only for distance rows), so the last few are kept:
  // a log's rows then cost no Cholesky factorisation each. Equal
  // covariances give the identical factor.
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
  SensorContext context;
  context.position[0] = s.position[0];
  context.position[1] = s.position[1];
  context.dt = dt;
  if (offset != nullptr) {
    context.offset[0] = offset[0];
    context.offset[1] = offset[1];
  }
  return s.type->create(setup.motion->index, m.y, *cached, context,
                        s.bias.enabled(), s.scale.enabled());
}

ceres::CostFunction* MakeMotionCost(const Setup& setup, double dt) {
  return setup.motion->create_cost(dt, setup.motion_noise.data());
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

namespace {

// The graph's parts, built in this order.
class Builder {
 public:
  Builder(const Setup& setup, const std::vector<Measurement>& rows,
          const std::string& log_path, const FactorGraphOptions& options,
          FactorGraph* graph)
      : setup_(setup),
        rows_(rows),
        log_path_(log_path),
        shared_(options.shared),
        graph_(graph),
        problem_(*graph->problem) {}

  void States(const std::vector<double>& extra_times);
  void SensorParameters();
  void AddParameterBlocks();
  void PriorAndMotion();
  Status Measurements();

 private:
  ResidualBlock Tag(ResidualKind kind, int sensor = -1, int row = -1) const {
    ResidualBlock tag;
    tag.kind = kind;
    tag.sensor = sensor;
    tag.row = row;
    tag.source = graph_->source;
    return tag;
  }
  ParameterBlock BlockTag(BlockKind kind, int sensor, double t) const {
    ParameterBlock tag;
    tag.kind = kind;
    tag.sensor = sensor;
    tag.t = t;
    tag.source = graph_->source;
    return tag;
  }
  void AddConstantBias(int s);
  void AddWalk(int s);
  void AddScale(int s);

  const Setup& setup_;
  const std::vector<Measurement>& rows_;
  const std::string& log_path_;
  SharedParameters* shared_;
  FactorGraph* graph_;
  LeastSquares& problem_;
  std::vector<int> row_state_;
};

void Builder::States(const std::vector<double>& extra_times) {
  std::vector<double> extra;
  for (double t : extra_times) {
    if (t > setup_.prior_t) extra.push_back(t);
  }
  ChooseStates(setup_, rows_, extra, &graph_->times, &row_state_);
  const int n = graph_->dim;
  graph_->states.resize(static_cast<size_t>(graph_->num_states()) * n);
  for (int k = 0; k < graph_->num_states(); ++k) {
    Eigen::Map<Eigen::VectorXd>(graph_->state(k), n) = setup_.prior_mean;
  }
}

void Builder::SensorParameters() {
  // A sensor without rows has no bias or scale blocks: nothing would
  // determine them.
  std::vector<int> rows_per_sensor(setup_.sensors.size(), 0);
  for (const Measurement& m : rows_) ++rows_per_sensor[m.sensor];
  graph_->sensors.assign(setup_.sensors.size(), SensorBlocks());
  for (size_t s = 0; s < setup_.sensors.size(); ++s) {
    const SensorSpec& spec = setup_.sensors[s];
    SensorBlocks& b = graph_->sensors[s];
    b.name = spec.name;
    b.gate = spec.gate;
    if (rows_per_sensor[s] == 0) continue;
    b.bias_model = spec.bias.model;
    b.bias_dim = spec.bias.enabled() ? spec.type->dim : 0;
    b.bias_estimated = spec.bias.estimated();
    if (spec.bias.model == ParameterModel::kConstant) {
      b.bias_times.assign(1, setup_.prior_t);
      b.bias_state.assign(1, 0);
    }
    b.has_scale = spec.scale.enabled();
    b.scale_estimated = spec.scale.estimated();
    if (b.has_scale) b.scale = spec.scale.value[0];
    if (shared_ != nullptr) {
      if (b.bias_model == ParameterModel::kConstant) {
        b.shared_bias = shared_->bias[s].data();
      }
      if (b.has_scale) b.shared_scale = &shared_->scale[s];
    }
  }
  // Random walks: a block at each state that holds rows of the sensor.
  for (size_t i = 0; i < rows_.size(); ++i) {
    SensorBlocks& b = graph_->sensors[rows_[i].sensor];
    const int k = row_state_[i];
    if (b.bias_model == ParameterModel::kRandomWalk &&
        (b.bias_state.empty() || k > b.bias_state.back())) {
      b.bias_times.push_back(graph_->times[k]);
      b.bias_state.push_back(k);
    }
  }
  for (size_t s = 0; s < setup_.sensors.size(); ++s) {
    SensorBlocks& b = graph_->sensors[s];
    if (b.shared_bias != nullptr) continue;
    const ParameterSpec& bias = setup_.sensors[s].bias;
    b.bias_values.resize(b.bias_times.size() * b.bias_dim);
    for (int j = 0; j < b.num_bias_blocks(); ++j) {
      Eigen::Map<Eigen::VectorXd>(b.bias(j), b.bias_dim) = bias.value;
    }
  }
}

void Builder::AddConstantBias(int s) {
  SensorBlocks& b = graph_->sensors[s];
  const SensorSpec& spec = setup_.sensors[s];
  // A shared block, and its prior, enter the problem once.
  if (b.shared_bias != nullptr) {
    b.bias_block.assign(1, AddSharedBlock(setup_, s, /*is_scale=*/false,
                                          graph_->source, shared_, &problem_));
    return;
  }
  ParameterBlock tag = BlockTag(BlockKind::kBias, s, setup_.prior_t);
  tag.constant = !b.bias_estimated;
  tag.angles = BiasAngleMask(spec);
  const int block = problem_.AddParameterBlock(b.bias(0), b.bias_dim, tag);
  b.bias_block.assign(1, block);
  if (b.bias_estimated && spec.bias.has_prior) {
    problem_.AddResidualBlock(
        MakeGaussianPrior(spec.bias.value, spec.bias.prior_cov), nullptr,
        {block}, Tag(ResidualKind::kParameterPrior, s));
  }
}

void Builder::AddWalk(int s) {
  SensorBlocks& b = graph_->sensors[s];
  const SensorSpec& spec = setup_.sensors[s];
  b.bias_block.resize(b.num_bias_blocks());
  for (int j = 0; j < b.num_bias_blocks(); ++j) {
    ParameterBlock tag = BlockTag(BlockKind::kWalkBias, s, b.bias_times[j]);
    tag.angles = BiasAngleMask(spec);
    b.bias_block[j] = problem_.AddParameterBlock(b.bias(j), b.bias_dim, tag);
  }
  if (spec.bias.has_prior) {
    problem_.AddResidualBlock(
        MakeGaussianPrior(spec.bias.value, spec.bias.prior_cov), nullptr,
        {b.bias_block[0]}, Tag(ResidualKind::kParameterPrior, s));
  }
  for (int j = 1; j < b.num_bias_blocks(); ++j) {
    problem_.AddResidualBlock(
        MakeRandomWalkFactor(spec.bias.q,
                             b.bias_times[j] - b.bias_times[j - 1]),
        nullptr, {b.bias_block[j - 1], b.bias_block[j]},
        Tag(ResidualKind::kRandomWalk, s));
  }
}

void Builder::AddScale(int s) {
  SensorBlocks& b = graph_->sensors[s];
  const SensorSpec& spec = setup_.sensors[s];
  if (b.shared_scale != nullptr) {
    b.scale_block = AddSharedBlock(setup_, s, /*is_scale=*/true, graph_->source,
                                   shared_, &problem_);
    return;
  }
  ParameterBlock tag = BlockTag(BlockKind::kScale, s, setup_.prior_t);
  tag.constant = !b.scale_estimated;
  b.scale_block = problem_.AddParameterBlock(b.scale_value(), 1, tag);
  if (b.scale_estimated && spec.scale.has_prior) {
    problem_.AddResidualBlock(
        MakeGaussianPrior(spec.scale.value, spec.scale.prior_cov), nullptr,
        {b.scale_block}, Tag(ResidualKind::kParameterPrior, s));
  }
}

void Builder::AddParameterBlocks() {
  const uint32_t angles = Mask(*setup_.motion);
  graph_->state_block.resize(graph_->num_states());
  for (int k = 0; k < graph_->num_states(); ++k) {
    ParameterBlock tag = BlockTag(BlockKind::kState, -1, graph_->times[k]);
    tag.angles = angles;
    graph_->state_block[k] =
        problem_.AddParameterBlock(graph_->state(k), graph_->dim, tag);
  }
  for (size_t s = 0; s < setup_.sensors.size(); ++s) {
    const SensorBlocks& b = graph_->sensors[s];
    if (b.bias_model == ParameterModel::kConstant && b.num_bias_blocks() > 0) {
      AddConstantBias(static_cast<int>(s));
    } else if (b.bias_model == ParameterModel::kRandomWalk &&
               b.num_bias_blocks() > 0) {
      AddWalk(static_cast<int>(s));
    }
    if (b.has_scale) AddScale(static_cast<int>(s));
  }
}

void Builder::PriorAndMotion() {
  graph_->prior = problem_.AddResidualBlock(
      MakeGaussianPrior(setup_.prior_mean, setup_.prior_cov,
                        setup_.motion->AngleMask()),
      nullptr, {graph_->state_block[0]}, Tag(ResidualKind::kStatePrior));
  graph_->motion_residuals.clear();
  for (int k = 0; k + 1 < graph_->num_states(); ++k) {
    graph_->motion_residuals.push_back(problem_.AddResidualBlock(
        MakeMotionCost(setup_, graph_->times[k + 1] - graph_->times[k]),
        nullptr, {graph_->state_block[k], graph_->state_block[k + 1]},
        Tag(ResidualKind::kMotion)));
  }
}

Status Builder::Measurements() {
  std::vector<const ceres::LossFunction*> losses(setup_.sensors.size());
  for (size_t s = 0; s < setup_.sensors.size(); ++s) {
    losses[s] = problem_.OwnLoss(MakeLoss(setup_.sensors[s].loss));
  }
  // Integrated types: the state and time of each sensor's previous row. A
  // sensor's first row has none: it opens the first interval and is not a
  // measurement itself (its interval's start is unknown; the prior's time
  // may lie long before the sensor started).
  std::vector<int> last_state(setup_.sensors.size(), -1);
  std::vector<double> last_t(setup_.sensors.size(), setup_.prior_t);
  std::vector<int> walk_index(setup_.sensors.size(), 0);
  graph_->measurements.clear();
  graph_->measurements.reserve(rows_.size());
  std::vector<int> blocks;
  for (size_t i = 0; i < rows_.size(); ++i) {
    const Measurement& m = rows_[i];
    const SensorSpec& spec = setup_.sensors[m.sensor];
    SensorBlocks& b = graph_->sensors[m.sensor];
    MeasurementEntry e;
    e.row = static_cast<int>(i);
    e.sensor = m.sensor;
    e.state = row_state_[i];
    e.y[0] = m.y[0];
    e.y[1] = m.y[1];
    double dt = 0.0;
    double offset[2] = {0.0, m.t - graph_->times[e.state]};
    blocks.clear();
    if (spec.type->num_states == 2) {
      if (last_state[m.sensor] < 0) {
        last_state[m.sensor] = e.state;
        last_t[m.sensor] = m.t;
        continue;
      }
      e.prev_state = last_state[m.sensor];
      dt = m.t - last_t[m.sensor];
      if (!(dt > 0.0)) {
        return Status::AtLine(
            log_path_, m.line,
            "sensor '" + spec.name + "' (" + spec.type->name +
                ") measures over the interval since its previous row, and "
                "this row's interval is empty");
      }
      if (e.prev_state == e.state) {
        return Status::AtLine(
            log_path_, m.line,
            "sensor '" + spec.name + "' (" + spec.type->name +
                ") measures over an interval, and this row shares the state "
                "of its previous row (closer than the time resolution, " +
                FormatDouble(setup_.time_resolution) +
                " s); rows of an integrated sensor must be further apart");
      }
      offset[0] = last_t[m.sensor] - graph_->times[e.prev_state];
      e.dt = dt;
      last_state[m.sensor] = e.state;
      last_t[m.sensor] = m.t;
      blocks.push_back(graph_->state_block[e.prev_state]);
    } else {
      offset[0] = offset[1];
      offset[1] = 0.0;
    }
    blocks.push_back(graph_->state_block[e.state]);
    if (b.bias_model == ParameterModel::kConstant) {
      e.bias_block = 0;
    } else if (b.bias_model == ParameterModel::kRandomWalk) {
      int& j = walk_index[m.sensor];
      while (j + 1 < b.num_bias_blocks() && b.bias_state[j + 1] <= e.state) ++j;
      e.bias_block = j;
    }
    if (e.bias_block >= 0) blocks.push_back(b.bias_block[e.bias_block]);
    if (b.has_scale) blocks.push_back(b.scale_block);
    e.residual = problem_.AddResidualBlock(
        MakeMeasurementCost(setup_, m, dt, offset), losses[m.sensor], blocks,
        Tag(ResidualKind::kMeasurement, m.sensor, e.row));
    graph_->measurements.push_back(e);
  }
  // Sorted by state, as FactorGraph::measurements promises (the filter and
  // the result walk them state by state): a row of a sensor with a larger
  // share tolerance may share a state earlier than one a row before it
  // made, so row order is not state order.
  std::stable_sort(graph_->measurements.begin(), graph_->measurements.end(),
                   [](const MeasurementEntry& a, const MeasurementEntry& b) {
                     return a.state < b.state;
                   });
  return Status::Ok();
}

}  // namespace

Status BuildFactorGraph(const Setup& setup,
                        const std::vector<Measurement>& rows,
                        const std::string& log_path,
                        const FactorGraphOptions& options, FactorGraph* graph) {
  if (options.problem != nullptr) {
    graph->problem = options.problem;
  } else {
    graph->owned_problem = std::make_unique<LeastSquares>();
    graph->problem = graph->owned_problem.get();
  }
  LeastSquares& problem = *graph->problem;
  if (problem.sensor_names.empty()) {
    for (const SensorSpec& s : setup.sensors)
      problem.sensor_names.push_back(s.name);
  }
  if (static_cast<int>(problem.source_names.size()) <= options.source) {
    problem.source_names.resize(options.source + 1);
  }
  problem.source_names[options.source] = log_path;
  if (static_cast<int>(problem.row_lines.size()) <= options.source) {
    problem.row_lines.resize(options.source + 1);
  }
  std::vector<int>& lines = problem.row_lines[options.source];
  lines.resize(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) lines[i] = rows[i].line;
  graph->setup = &setup;
  graph->motion = setup.motion;
  graph->dim = setup.state_dim();
  graph->source = options.source;
  Builder builder(setup, rows, log_path, options, graph);
  builder.States(options.extra_times);
  problem.Reserve(problem.num_parameter_blocks() + graph->num_states() + 8,
                  problem.num_residual_blocks() + graph->num_states() +
                      static_cast<int>(rows.size()) + 8);
  builder.SensorParameters();
  builder.AddParameterBlocks();
  builder.PriorAndMotion();
  return builder.Measurements();
}

}  // namespace fgs
