// The factor graph of a log: its states, the blocks of its biases and
// scales, and the residuals that tie them, built into a LeastSquares problem
// (problems/least_squares.h).
//
// States. One state at the prior's time (and, for the calibrator, at every
// truth time), and one at every row time that lies more than the row's
// share tolerance from the states of rows before it. A row closer than that
// to a state shares it, and is predicted from it by the motion model's mean
// over the offset (SensorContext::offset). The tolerance is the setup's
// time_resolution (1e-4 s by default): two states microseconds apart would
// give a motion factor 1e15 times stiffer than its neighbours, which no
// solver handles in double precision. For a motion model that shares
// nearby rows (ct), a sensor's tolerance is the offset at which the motion
// noise over it reaches a tenth of the sensor's noise std (kShareNoiseFraction,
// at most kMaxShareTolerance): a range between two odometry rows then
// shares the nearer one's state instead of splitting the interval, at the
// cost of 1 % of its variance (docs/solver.md). An integrated type's rows
// (two-state, over the interval since the sensor's previous row) keep the
// time resolution: sharing the previous row's state would empty the
// interval.
//
// Residuals: the prior on the first state, a motion factor between
// consecutive states, one factor per row, the prior of each estimated bias
// and scale, and a random-walk factor between consecutive bias states.

#ifndef FGS_PROBLEMS_FACTOR_GRAPH_H_
#define FGS_PROBLEMS_FACTOR_GRAPH_H_

#include <memory>
#include <string>
#include <vector>

#include "problems/least_squares.h"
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
  // state that holds rows of this sensor.
  std::vector<double> bias_times;
  std::vector<int> bias_state;  // the state index at each bias time
  std::vector<double> bias_values;
  std::vector<int> bias_block;  // the LeastSquares block of each
  bool bias_estimated = false;
  bool has_scale = false;
  bool scale_estimated = false;
  double scale = 0.0;
  int scale_block = -1;
  // The sensor's chi-square gate probability (SensorSpec::gate), 0 = off.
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
  double* scale_value() {
    return shared_scale != nullptr ? shared_scale : &scale;
  }
  const double* scale_value() const {
    return shared_scale != nullptr ? shared_scale : &scale;
  }
};

// A measurement row in the graph.
struct MeasurementEntry {
  int row = 0;  // index into the sorted rows
  int sensor = 0;
  int state = 0;        // the state the row is tied to
  int prev_state = -1;  // two-state types: the state at the interval's start
  int bias_block = -1;  // the sensor's bias block used (SensorBlocks), or -1
  int residual = -1;    // in the LeastSquares problem
  double y[2] = {0.0, 0.0};  // the row's values
  double dt = 0.0;           // two-state types: the interval's length
};

class FactorGraph {
 public:
  FactorGraph();
  FactorGraph(const FactorGraph&) = delete;
  FactorGraph& operator=(const FactorGraph&) = delete;

  const Setup* setup = nullptr;  // the setup it was built from (outlives it)
  const MotionModelInfo* motion = nullptr;
  int dim = 0;
  int source = 0;              // this log's index in the problem
  std::vector<double> times;   // state times, increasing; times[0] = prior
  std::vector<double> states;  // times.size() x dim
  std::vector<int> state_block;
  std::vector<SensorBlocks> sensors;
  std::vector<MeasurementEntry> measurements;  // sorted by state
  // motion[k] ties state k to state k + 1 (residual indices).
  std::vector<int> motion_residuals;
  int prior = -1;  // the first state's prior (a residual index)

  // The problem the graph is built into: its own, or a caller's.
  LeastSquares* problem = nullptr;

  int num_states() const { return static_cast<int>(times.size()); }
  double* state(int k) { return &states[static_cast<size_t>(k) * dim]; }
  const double* state(int k) const {
    return &states[static_cast<size_t>(k) * dim];
  }
  const ceres::CostFunction& motion_cost(int k) const {
    return *problem->residual(motion_residuals[k]).cost;
  }

  // Every block a solver moves, in an elimination order that keeps the
  // information matrix banded: each state followed by the random-walk bias
  // blocks at its time, then (with include_constants) the constant biases
  // and scales. Blocks with nothing to move (constant, or held whole by a
  // truth) are left out.
  std::vector<int> OrderedBlocks(bool include_constants = true) const;

  // The problem, when the graph made its own.
  std::unique_ptr<LeastSquares> owned_problem;

  // Moves the graph's problem (built on its own against `into`'s first
  // first_own blocks: LeastSquares::Append) to the end of `into`, and
  // renumbers the graph's blocks and residuals to match.
  void MoveInto(LeastSquares* into, int first_own);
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
  std::vector<int> bias_block;  // in the problem, -1 until added
  std::vector<int> scale_block;
};

// The problem block of sensor `sensor`'s shared constant bias (is_scale:
// its scale), added with its prior (when estimated and given one) unless
// it is there: what BuildFactorGraph does for the first log with rows of
// the sensor. source: the log named in its messages.
int AddSharedBlock(const Setup& setup, int sensor, bool is_scale, int source,
                   SharedParameters* shared, LeastSquares* problem);

struct FactorGraphOptions {
  // Add into this problem (outliving the graph) instead of the graph's own.
  LeastSquares* problem = nullptr;
  // Constant biases and scales live here (made for the same setup).
  SharedParameters* shared = nullptr;
  // More state times besides the prior's and the rows' (a truth's); those
  // before the prior's time are ignored. Any order.
  std::vector<double> extra_times;
  // The log's index in the problem (LeastSquares::source_names).
  int source = 0;
};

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

// The cost of a row; dt is the interval of two-state types, offset the
// row's (and its interval start's) time minus its states' times.
ceres::CostFunction* MakeMeasurementCost(const Setup& setup,
                                         const Measurement& m, double dt,
                                         const double offset[2]);
// The motion cost over dt > 0.
ceres::CostFunction* MakeMotionCost(const Setup& setup, double dt);
// The sensor's robust loss, or nullptr. The caller owns it.
ceres::LossFunction* MakeLoss(const LossSpec& loss);
// The measurement covariance of a row, including the motion model's share
// for integrated types (distance: q dt^3 / 12, the speed bridge).
Eigen::MatrixXd MeasurementCovariance(const Setup& setup,
                                      const SensorSpec& sensor, double dt);
// A row's share tolerance (above): how far from a state's time it may be
// and still share it.
constexpr double kShareNoiseFraction = 0.1;
constexpr double kMaxShareTolerance = 0.5;
double ShareTolerance(const Setup& setup, const SensorSpec& sensor);

// The angle components of a sensor's bias, as a bit mask: a bearing
// offset wraps; the rate offset of an integrated type does not.
uint32_t BiasAngleMask(const SensorSpec& sensor);

}  // namespace fgs

#endif  // FGS_PROBLEMS_FACTOR_GRAPH_H_
