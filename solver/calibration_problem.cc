#include "solver/calibration_problem.h"

#include <mutex>

#include "glog/logging.h"
#include "solver/core/parallel_for.h"
#include "solver/initializer.h"

namespace fgs {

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
      b.name = "sensor '" + spec.name + "' " + (is_scale ? "scale" : "bias");
      blocks.push_back(b);
    }
  }
  return blocks;
}

JointProblem::JointProblem(const Setup& setup)
    : shared_(setup), gated_(static_cast<int>(setup.sensors.size())) {}

int JointProblem::Block(const SharedBlock& b) const {
  return b.is_scale ? shared_.scale_block[b.sensor]
                    : shared_.bias_block[b.sensor];
}

double* JointProblem::Data(const SharedBlock& b) {
  return b.is_scale ? &shared_.scale[b.sensor] : shared_.bias[b.sensor].data();
}

std::vector<int> JointProblem::StateBlocks() const {
  std::vector<int> blocks;
  for (const auto& g : graphs_) {
    const std::vector<int> own = g->OrderedBlocks(/*include_constants=*/false);
    blocks.insert(blocks.end(), own.begin(), own.end());
  }
  return blocks;
}

Status JointProblem::Build(const Setup& setup,
                           const std::vector<CalibrationLog>& logs,
                           const std::vector<SharedBlock>& shared_blocks,
                           const std::set<int>& held, const JointProblem* warm,
                           const FleetShare& share, int num_threads,
                           Progress* progress) {
  const bool warm_ok = warm != nullptr && warm->graphs_.size() == logs.size();
  first_log_ = share.first_log;
  const int num_logs =
      share.num_logs > 0 ? share.num_logs : static_cast<int>(logs.size());
  problem_.source_names.resize(num_logs);
  // The shared blocks of every rank's logs, first and alike everywhere.
  std::vector<char> has_rows(setup.sensors.size(), 0);
  for (const CalibrationLog& log : logs) {
    for (const Measurement& m : log.rows) has_rows[m.sensor] = 1;
  }
  for (const SharedBlock& b : shared_blocks) {
    if (FirstRankWith(share.exchange, has_rows[b.sensor] != 0) >= 0) {
      AddSharedBlock(setup, b.sensor, b.is_scale, /*source=*/0, &shared_,
                     &problem_);
    }
  }
  if (warm_ok) {
    for (const SharedBlock& b : shared_blocks) {
      const std::vector<double>& from =
          b.is_scale ? std::vector<double>(1, warm->shared_.scale[b.sensor])
                     : warm->shared_.bias[b.sensor];
      std::copy(from.begin(), from.end(), Data(b));
    }
  }
  for (int h : held) {  // as if the data said nothing
    const SharedBlock& b = shared_blocks[h];
    const ParameterSpec& p = b.is_scale ? setup.sensors[b.sensor].scale
                                        : setup.sensors[b.sensor].bias;
    std::copy(p.value.data(), p.value.data() + b.dim, Data(b));
  }
  constraints_.resize(logs.size());
  gated_measurements_.resize(logs.size());
  // The constant biases and scales held at a value (not calibrated) that
  // this rank's logs have rows of are shared too: added here, before the
  // graphs, so that building a graph only reads shared_.
  for (size_t s = 0; s < setup.sensors.size(); ++s) {
    if (!has_rows[s]) continue;
    const SensorSpec& spec = setup.sensors[s];
    if (spec.bias.model == ParameterModel::kConstant) {
      AddSharedBlock(setup, static_cast<int>(s), /*is_scale=*/false, first_log_,
                     &shared_, &problem_);
    }
    if (spec.scale.enabled()) {
      AddSharedBlock(setup, static_cast<int>(s), /*is_scale=*/true, first_log_,
                     &shared_, &problem_);
    }
  }
  // The graphs, each built on its own in parallel against the shared
  // blocks, then appended to the one problem in log order: the problem
  // that building them into it one after another makes. A log's fault is
  // every rank's (so that no rank waits for one that stopped); the first
  // in log order is reported.
  const int num_shared = problem_.num_parameter_blocks();
  graphs_.resize(logs.size());
  std::vector<Status> statuses(logs.size());
  ParallelFor(num_threads, static_cast<int>(logs.size()), [&](int i) {
    const CalibrationLog& log = logs[i];
    std::unique_ptr<LeastSquares> part = problem_.PartAgainst(num_shared);
    FactorGraphOptions o;
    o.problem = part.get();
    o.shared = &shared_;
    o.source = first_log_ + i;
    if (log.has_truth) {
      o.extra_times = TruthStateTimes(log.truth, setup.prior_t, log.rows);
    }
    graphs_[i] = std::make_unique<FactorGraph>();
    statuses[i] =
        BuildFactorGraph(setup, log.rows, log.path, o, graphs_[i].get());
    graphs_[i]->owned_problem = std::move(part);
  });
  Status built;
  for (size_t i = 0; i < logs.size() && built.ok(); ++i) built = statuses[i];
  if (built.ok()) {
    // Room for all of them first, so that appending never regrows.
    int blocks = problem_.num_parameter_blocks();
    int residuals = problem_.num_residual_blocks();
    int64_t entries = problem_.num_block_entries();
    for (const auto& graph : graphs_) {
      blocks += graph->problem->num_parameter_blocks() - num_shared;
      residuals += graph->problem->num_residual_blocks();
      entries += graph->problem->num_block_entries();
    }
    problem_.Reserve(blocks, residuals, entries);
    for (auto& graph : graphs_) graph->MoveInto(&problem_, num_shared);
  }
  FGS_RETURN_IF_ERROR(AgreeOnStatus(share.exchange, built));
  // ... then each log started on its own, the logs in parallel: each
  // touches only its own graph's states and blocks.
  std::vector<std::vector<GatedMeasurement>> gated(logs.size());
  std::mutex mutex;
  int started = 0;
  ParallelFor(num_threads, static_cast<int>(logs.size()), [&](int i) {
    const CalibrationLog& log = logs[i];
    FactorGraph& g = *graphs_[i];
    const FactorGraph* before = warm_ok ? warm->graphs_[i].get() : nullptr;
    if (before != nullptr && before->states.size() == g.states.size()) {
      g.states = before->states;
      for (size_t s = 0; s < g.sensors.size(); ++s) {
        if (g.sensors[s].shared_bias == nullptr) {
          g.sensors[s].bias_values = before->sensors[s].bias_values;
        }
      }
      gated_measurements_[i] = warm->gated_measurements_[i];
    } else {
      // Each log on its own: its filter holds the calibration at its prior.
      InitializeStates(InitialGuess::kSmoother, &g, &gated[i]);
      for (const GatedMeasurement& m : gated[i]) {
        gated_measurements_[i].push_back(m.measurement);
      }
      if (log.has_truth) InitializeFromTruth(log.truth, &g);
    }
    if (log.has_truth) {
      ApplyTruth(log.truth, &g, &constraints_[i]);
      if (before == nullptr) PredictFreeStates(constraints_[i], &g);
    }
    std::lock_guard<std::mutex> lock(mutex);
    ++started;
    if (progress != nullptr) {
      progress->Update("starting the logs", [&]() {
        return std::to_string(started) + " of " + std::to_string(logs.size());
      });
    }
  });
  for (size_t i = 0; i < logs.size(); ++i) {
    const FactorGraph& g = *graphs_[i];
    for (const GatedMeasurement& m : gated[i]) {
      GatedRow row;
      row.source = first_log_ + static_cast<int>(i);
      row.row = g.measurements[m.measurement].row;
      row.line = logs[i].rows[row.row].line;
      row.sensor = g.measurements[m.measurement].sensor;
      row.nis = m.nis;
      row.threshold = m.threshold;
      gated_.Add(row);
    }
    for (int m : gated_measurements_[i]) {
      problem_.residual(g.measurements[m].residual).active = false;
    }
    VLOG(1) << "log " << first_log_ + i + 1 << "/" << num_logs << " "
            << logs[i].path << ": " << logs[i].rows.size() << " rows, "
            << g.num_states() << " states";
  }
  if (warm_ok) gated_ = warm->gated_;
  for (int h : held) {
    const int block = Block(shared_blocks[h]);
    if (block >= 0) problem_.parameter(block).constant = true;
  }
  return Status::Ok();
}

}  // namespace fgs
