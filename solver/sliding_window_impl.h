// Private to solver/sliding_window*.cc: the window's blocks, factors and
// state (SlidingWindow::Impl), shared by the files that build its graph,
// gate its rows, solve it and report its estimates. Not installed API.

#ifndef FGS_SOLVER_SLIDING_WINDOW_IMPL_H_
#define FGS_SOLVER_SLIDING_WINDOW_IMPL_H_

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include "Eigen/LU"
#include "ceres/cost_function.h"
#include "ceres/loss_function.h"
#include "ceres/problem.h"
#include "ceres/solver.h"
#include "factors/angles.h"
#include "factors/linear_factor.h"
#include "factors/motion_prediction.h"
#include "factors/state_dependent_noise.h"
#include "glog/logging.h"
#include "problems/factor_graph.h"
#include "problems/output_file.h"
#include "solver/ceres_solve.h"
#include "solver/core/gate.h"
#include "solver/core/robust_loss.h"
#include "solver/sliding_window.h"
#include "solver/window_qr.h"

namespace fgs {
namespace window_internal {

constexpr double kNoTime = -std::numeric_limits<double>::infinity();
constexpr int kMaxDropWarnings = 100;
constexpr int kKeptGatedRows = 10;  // per sensor, for the report
// The gate's stand-in covariance for a parameter without a prior that no
// processed row has informed yet (as the batch filter's,
// solver/initializer.cc).
constexpr double kFlatVariance = 1e8;

using Clock = std::chrono::steady_clock;

inline double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

inline double ThreadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) +
         1e-9 * static_cast<double>(ts.tv_nsec);
}

// A parameter block of the window.
struct Block {
  enum class Kind { kState, kWalk, kBias, kScale };
  Kind kind = Kind::kState;
  double t = kNoTime;     // states and random-walk biases; kNoTime: constants
  int sensor = -1;        // biases and scales
  bool fixed = false;     // held at its value (a calibrated parameter)
  uint64_t id = 0;        // unique over the run: the factorisation's key
  std::vector<double> x;  // the current estimate, x_ref + dx
  std::vector<double> x_ref;  // the origin of dx, fixed for the block's life
  Block* state = nullptr;     // kWalk: the state at its time, while it is live
  int order = -1;             // column block in the current factorisation
  // Its column block in the factorisation of step qr_step (the gate's
  // covariances come from the last step's).
  int qr_index = -1;
  int64_t qr_step = 0;
  // A factor touching it was added, removed or relinearised since the last
  // factorisation: its elimination must be redone.
  bool dirty = true;
  int size() const { return static_cast<int>(x.size()); }
};

// A factor's rows in the window's coordinates dx = x - x_ref, linearised at
// some point x_lin:  r(x) ~ rhs + sum_k J_k dx_k,
// rhs = r(x_lin) + sum_k J_k (x_ref_k - x_lin_k). With a robust loss, the
// rows are the loss-corrected ones and raw_* the uncorrected model.
struct Linearization {
  bool valid = false;
  std::vector<int> free;  // indices into Factor::blocks of the free blocks
  std::vector<std::vector<double>> J;  // per free block, row-major m x size
  std::vector<double> rhs;
  std::vector<std::vector<double>> raw_J;
  std::vector<double> raw_rhs;
  double sqrt_rho1 = 1.0;  // the loss's sqrt(rho') at x_lin
};

// Blocks in elimination order, with their keys and sizes for WindowQr.
struct Ordering {
  std::vector<Block*> blocks;
  std::vector<uint64_t> keys;
  std::vector<int> sizes;
};

// A cost of the window: a Ceres cost function over some blocks.
struct Factor {
  enum class Kind {
    kPrior,           // the setup's prior on the first state
    kMotion,          // state a -> state b
    kMeasurement,     // a row
    kWalk,            // random-walk bias a -> b
    kParameterPrior,  // a bias's or scale's prior
    kMarginal,        // the linear prior left by marginalisation
  };
  Kind kind = Kind::kMeasurement;
  std::unique_ptr<ceres::CostFunction> cost;
  // The cost, if its noise depends on the state (a kMotion factor's may).
  StateDependentNoise* noise = nullptr;
  const ceres::LossFunction* loss = nullptr;
  std::vector<Block*> blocks;
  // The time of the newest data it carries: filtered estimates at t use the
  // factors with time <= t.
  double t = kNoTime;
  Measurement row;  // kMeasurement
  // kMeasurement of an integrated sensor: the interval's start time (the
  // sensor's previous row's), which may lie a little off the time of its
  // start state blocks[0].
  double start_t = kNoTime;
  Linearization lin;
  // The residual last evaluated, at the blocks' values x_cache (in block
  // order), with the noise then held; r_valid is cleared when the noise
  // moves (Impl::Residual).
  std::vector<double> r_cache, x_cache;
  bool r_valid = false;
  // A state-dependent noise's reference: the blocks' values it was last
  // held at (Impl::HoldNoise); empty until it has been.
  std::vector<double> noise_x;
  // Whether the blocks' values are `values` (in block order), compared
  // value by value, so that no writer of a block's x has to remember to
  // clear a cache.
  bool IsAt(const std::vector<double>& values) const;
  // The blocks' values, in block order.
  void CopyValues(std::vector<double>* values) const;
  // A LinearFactor: its linearisation is exact everywhere.
  bool linear() const {
    return kind != Kind::kMotion && kind != Kind::kMeasurement;
  }
};

// Orders blocks by time, a state before the biases at its time.
inline bool TimeOrder(const Block* a, const Block* b) {
  if (a->t != b->t) return a->t < b->t;
  return (a->kind == Block::Kind::kState) > (b->kind == Block::Kind::kState);
}

}  // namespace window_internal

// This header is private to the window's own files (above).
using window_internal::Block;
using window_internal::Clock;
using window_internal::Factor;
using window_internal::kFlatVariance;
using window_internal::kKeptGatedRows;
using window_internal::kMaxDropWarnings;
using window_internal::kNoTime;
using window_internal::Linearization;
using window_internal::Ordering;
using window_internal::SecondsSince;
using window_internal::ThreadCpuSeconds;
using window_internal::TimeOrder;

struct SlidingWindow::Impl {
  // One sensor's blocks and chains.
  struct SensorState {
    std::unique_ptr<Block> bias;   // constant bias, once the sensor has rows
    std::unique_ptr<Block> scale;  // constant scale, likewise
    // Live random-walk bias blocks, by time (a suffix of the sensor's chain).
    std::vector<std::unique_ptr<Block>> walk;
    bool walk_marginalized = false;  // an earlier block of the chain is gone
    // Integrated types: the state at this sensor's latest row, where its
    // next interval starts.
    Block* anchor = nullptr;
    bool has_rows = false;
    // How far from a state's time a row may be and still share it.
    double tolerance = 0.0;
    // Integrated types: the earliest row, which opens the first interval.
    double first_t = kNoTime;
    Measurement first_row;
    double last_row_t = kNoTime;
    std::unique_ptr<ceres::LossFunction> loss;
  };

  Impl(const Setup& s, const WindowOptions& o);

  Status Push(const Measurement& m);
  Status PushRow(const Measurement& m);
  Status Process();
  Status ProcessStep();
  Status WindowEstimates(std::vector<WindowEstimate>* estimates,
                         std::vector<ParameterEstimate>* parameters);

  // Push's parts.
  // The state a row at t shares: the nearest in the window within the
  // sensor's share tolerance (problems/factor_graph.h), else a new one.
  Block* FindOrInsertState(double t, double tolerance);
  Block* NearestState(double t, double tolerance) const;
  Eigen::VectorXd Predict(const Block& from, ceres::CostFunction* motion,
                          double dt);
  void AddFactor(Factor::Kind kind, ceres::CostFunction* cost,
                 std::vector<Block*> blocks, double t,
                 const ceres::LossFunction* loss = nullptr,
                 const Measurement* row = nullptr);
  void RemoveFactor(const Factor* f);
  // An integrated row's factor whose interval a new row at `start` split:
  // rebuilt to measure from `start`.
  void RestartInterval(const Factor* split, Block* start, double start_t);
  Factor* FindFactor(Factor::Kind kind, const Block* a, const Block* b);
  Block* ConstantBlock(int sensor, bool scale);
  Block* WalkBlock(int sensor, double t, Block* state);
  ceres::CostFunction* RowCost(const Measurement& m, const Block* prev,
                               double start_t, double state_t) const;
  void AddMeasurement(const Measurement& m, Block* prev, double start_t,
                      Block* state, const std::vector<Block*>& parameters);
  void Drop(const Measurement& m, const std::string& why);
  bool PassesGate(const Measurement& m, Block* prev, double start_t,
                  double state_t);
  Status OpenInterval(const Measurement& m, double tolerance);
  // A row's bias and scale blocks at its state.
  std::vector<Block*> ParametersAt(int sensor, Block* state);
  bool Solved(const Block* b) const;
  bool IsAnchor(const Block* state) const;

  std::unique_ptr<Block> NewBlock(Block::Kind kind, double t, const double* x,
                                  int size);

  // Process's parts.
  void Number(Ordering* o);
  void Offset(const Block& b, double sign, std::vector<double>* d) const;
  Status LinearizeFactor(Factor* f);
  Status IsStale(Factor* f, bool* stale);
  void AddRowsOf(const Factor& f, WindowQr* qr);
  Status Factorize(WindowQr* qr, const Ordering& o, int dropped,
                   int first_dirty, int num_marginalized, double t_limit);
  void SetFromStep(const WindowQr& qr, const Ordering& o,
                   const Eigen::VectorXd& dx);
  Status Solve();
  Status SolveCeres();
  Status FilteredAt(Block* state, WindowEstimate* estimate,
                    std::vector<ParameterEstimate>* parameters);
  // The estimated bias and scale blocks that a filtered estimate at state
  // time t reports, in the setup's order (ParametersAt's): each sensor's
  // constant bias or its random-walk bias state at t, then its scale.
  std::vector<const Block*> ParameterBlocksAt(double t) const;
  // A bias or scale block's estimate, as fgs_smooth reports it.
  ParameterEstimate ParameterOf(const Block& b, double t, const double* x,
                                const Eigen::MatrixXd& P) const;
  void Marginalize(const std::vector<Block*>& leaving);
  WindowEstimate EstimateOf(const Block& state, const Eigen::MatrixXd& P) const;
  std::string Label(const Block& b) const;
  // An error of a factor: a row's names its file and line.
  Status Fault(const Factor& f, const std::string& what) const;
  // A motion factor whose noise depends on the state holds it at the
  // current point (factors/state_dependent_noise.h): nothing to do if it is
  // held there already; the cached residual is rewhitened where the cost
  // can, else dropped. False if it has no such noise.
  bool HoldNoise(Factor* f);
  // The window's cost at the current estimate (+infinity where a factor
  // cannot be evaluated), from each factor's cached residual where it is
  // still at the current point.
  double TotalCost();
  // The factor's residual at the current point, evaluated unless cached
  // there; null where it cannot be evaluated.
  const double* Residual(Factor* f);
  // Records r as the factor's residual at its blocks' current values.
  void CacheResidual(Factor* f, const double* r);

  Setup setup;
  WindowOptions options;
  Status options_status;
  int n = 0;  // state dimension
  std::vector<bool> state_angles;
  std::vector<int> state_angle_indices;  // the i with state_angles[i]

  // Live states by time: [0, first_main) have left the window but are still
  // needed (anchors of pending intervals), [first_main, end) the window.
  std::vector<std::unique_ptr<Block>> states;
  int first_main = 0;
  std::vector<SensorState> sensors;
  std::vector<std::unique_ptr<Factor>> factors;

  // The current factorisation's column blocks; the first num_leaving are
  // marginalised at the end of the step.
  Ordering main;
  int num_leaving = 0;
  WindowQr qr;
  // How many leading blocks of qr's factorisation have been marginalised
  // since it was made (-1: it is not to be reused).
  int qr_dropped = -1;
  WindowQr sub_qr;    // filtered estimates of inserted states
  WindowQr final_qr;  // WindowEstimates
  uint64_t next_id = 1;

  bool dirty = false;
  double reported_t = kNoTime;  // filtered estimates are reported after it
  std::vector<WindowEstimate> filtered;
  std::vector<WindowEstimate> departed;
  std::vector<ParameterEstimate> filtered_parameters;  // parameter_estimates
  std::vector<ParameterEstimate> departed_parameters;
  bool has_newest = false;
  WindowEstimate newest;
  WindowCounters counters;
  LatencyHistogram latency;
  LatencyHistogram cpu_latency;
  double push_seconds = 0.0;  // since the last Process
  double push_cpu_seconds = 0.0;
  int drop_warnings = 0;
  WindowGateVerdict last_gate;
  // qr is the last successful step's factorisation (a failed step may have
  // left it half made: then rows pass untested).
  bool qr_for_gate = false;
  GatedRows gated;
  std::vector<double> gate_threshold;  // by sensor; < 0: not computed yet

  bool any_held_noise = false;  // a factor's noise depends on the state
  // Linearisation scratch.
  std::vector<double*> jac_ptrs;
  std::vector<const double*> jac_const;
  std::vector<int> jac_blocks;
  std::vector<double*> params;
  std::vector<double*> loss_jacobians;
  std::vector<int> loss_cols;
  std::vector<double> residual;
  std::vector<double> predicted;
  std::vector<double> dx_block;
  // Solve's blocks' values before each step, kept across steps.
  std::vector<std::vector<double>> before_step;
};

}  // namespace fgs

#endif  // FGS_SOLVER_SLIDING_WINDOW_IMPL_H_
