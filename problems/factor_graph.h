// The factor graph of a log: a state at the prior's time and at every
// distinct measurement time, the parameter blocks of biases and scales, and
// the Ceres problem that ties them together. Built by BuildFactorGraph.

#ifndef FGS_PROBLEMS_FACTOR_GRAPH_H_
#define FGS_PROBLEMS_FACTOR_GRAPH_H_

#include <memory>
#include <string>
#include <vector>

#include "ceres/problem.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/status.h"

namespace fgs {

// One sensor's bias and scale blocks.
struct SensorBlocks {
  std::string name;
  ParameterModel bias_model = ParameterModel::kNone;
  int bias_dim = 0;
  // Constant: one block at the prior's time. Random walk: one block per
  // distinct time of this sensor's rows.
  std::vector<double> bias_times;
  std::vector<int> bias_state;  // the state index at each bias time
  std::vector<double> bias_values;
  bool bias_estimated = false;
  bool has_scale = false;
  bool scale_estimated = false;
  double scale = 0.0;
  // The sensor's chi-square gate probability (SensorSpec::gate), 0 = off;
  // applied by the initial-guess filter (solver/gating.h).
  double gate = 0.0;

  // Constant biases and scales shared between graphs (SharedParameters)
  // live there; these point to them, or are null.
  double* shared_bias = nullptr;
  double* shared_scale = nullptr;

  int num_bias_blocks() const { return static_cast<int>(bias_times.size()); }
  double* bias(int j) {
    return shared_bias != nullptr ? shared_bias : &bias_values[j * bias_dim];
  }
  const double* bias(int j) const {
    return shared_bias != nullptr ? shared_bias : &bias_values[j * bias_dim];
  }
  // The scale's parameter block.
  double* scale_block() {
    return shared_scale != nullptr ? shared_scale : &scale;
  }
  const double* scale_block() const {
    return shared_scale != nullptr ? shared_scale : &scale;
  }
};

// A measurement row in the graph.
struct MeasurementEntry {
  int row = 0;  // index into the sorted rows
  int sensor = 0;
  int state = 0;        // the state at the row's time
  int prev_state = -1;  // two-state types: the state at the interval's start
  int bias_block = -1;  // the bias block used, -1 if none
  ceres::ResidualBlockId id = nullptr;
  const ceres::CostFunction* cost = nullptr;
  std::vector<double*> blocks;  // as passed to the cost
};

// Deletes the problem only if the graph made it: BuildFactorGraph may add
// into a caller's problem instead (FactorGraphOptions::problem). Converts
// from std::default_delete, so a std::unique_ptr<ceres::Problem> may be
// assigned to FactorGraph::problem.
struct ProblemDeleter {
  ProblemDeleter() = default;
  ProblemDeleter(std::default_delete<ceres::Problem>) {}  // NOLINT: implicit
  bool owned = true;
  void operator()(ceres::Problem* p) const {
    if (owned) delete p;
  }
};

class FactorGraph {
 public:
  FactorGraph();
  FactorGraph(const FactorGraph&) = delete;
  FactorGraph& operator=(const FactorGraph&) = delete;

  StateType state_type = StateType::kCv;
  int dim = 0;
  std::vector<double> times;   // state times, increasing; times[0] = prior
  std::vector<double> states;  // times.size() x dim
  std::vector<SensorBlocks> sensors;
  std::vector<MeasurementEntry> measurements;  // sorted by state
  // motion[k] ties state k to state k + 1.
  std::vector<ceres::ResidualBlockId> motion;
  std::vector<const ceres::CostFunction*> motion_costs;
  ceres::ResidualBlockId prior = nullptr;
  std::unique_ptr<ceres::Problem, ProblemDeleter> problem;

  int num_states() const { return static_cast<int>(times.size()); }
  double* state(int k) { return &states[static_cast<size_t>(k) * dim]; }
  const double* state(int k) const {
    return &states[static_cast<size_t>(k) * dim];
  }

  // Every parameter block that is estimated, in an elimination order that
  // keeps the information matrix banded: each state followed by the random-
  // walk bias blocks at its time, then the constant biases and scales
  // (left out with include_constants = false, e.g. when they are shared
  // between graphs and listed once by the caller).
  struct Block {
    double* data;
    int size;
    std::string label;  // "state 12", "bias gnss", "scale beacon_1", ...
  };
  std::vector<Block> OrderedBlocks(bool include_constants = true) const;
};

// Constant biases and scales shared by several graphs built into one
// problem (the calibrator: one graph per log, one calibration). One entry
// per setup sensor; the first graph with rows of a sensor adds its blocks,
// and their priors, to the problem, so that a prior is counted once.
struct SharedParameters {
  SharedParameters() = default;
  explicit SharedParameters(const Setup& setup);
  SharedParameters(const SharedParameters&) = delete;
  SharedParameters& operator=(const SharedParameters&) = delete;

  std::vector<std::vector<double>> bias;  // the value, or zeros
  std::vector<double> scale;
  std::vector<bool> bias_added;  // the block is in the problem
  std::vector<bool> scale_added;
};

struct FactorGraphOptions {
  // Add into this problem (made with FactorGraphProblemOptions(), outliving
  // the graph) instead of the graph's own.
  ceres::Problem* problem = nullptr;
  // Constant biases and scales live here (made for the same setup).
  SharedParameters* shared = nullptr;
  // More state times besides the prior's and the rows' (e.g. a truth's);
  // those before the prior's time are ignored. Any order.
  std::vector<double> extra_times;
};

// The options a problem needs to hold a graph: it owns costs and losses.
ceres::Problem::Options FactorGraphProblemOptions();

// Builds the graph of sorted, checked rows (ReadLog's output). The states
// start at the prior's mean; see solver/initializer.h for a better start.
// log_path names the log in error messages.
Status BuildFactorGraph(const Setup& setup,
                        const std::vector<Measurement>& rows,
                        const std::string& log_path, FactorGraph* graph);
Status BuildFactorGraph(const Setup& setup,
                        const std::vector<Measurement>& rows,
                        const std::string& log_path,
                        const FactorGraphOptions& options, FactorGraph* graph);

// The building blocks, shared with the sliding window.

// A measurement cost for a row; dt is the interval of two-state types.
ceres::CostFunction* MakeMeasurementCost(const Setup& setup,
                                         const Measurement& m, double dt);
// The motion cost over dt > 0.
ceres::CostFunction* MakeMotionCost(const Setup& setup, double dt);
// The sensor's robust loss, or nullptr. The caller owns it.
ceres::LossFunction* MakeLoss(const LossSpec& loss);
// The measurement covariance of a row, including the motion model's share
// for integrated types (distance: q dt^3 / 12, the speed bridge).
Eigen::MatrixXd MeasurementCovariance(const Setup& setup,
                                      const SensorSpec& sensor, double dt);

}  // namespace fgs

#endif  // FGS_PROBLEMS_FACTOR_GRAPH_H_
