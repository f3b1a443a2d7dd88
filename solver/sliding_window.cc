#include "solver/sliding_window.h"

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
#include "solver/window_qr.h"

namespace fgs {
namespace {

constexpr double kNoTime = -std::numeric_limits<double>::infinity();
constexpr int kMaxDropWarnings = 100;
constexpr int kKeptGatedRows = 10;  // per sensor, for the report
// The gate's stand-in covariance for a parameter without a prior that no
// processed row has informed yet (as the batch filter's,
// solver/initializer.cc).
constexpr double kFlatVariance = 1e8;

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

double ThreadCpuSeconds() {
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
  // A LinearFactor: its linearisation is exact everywhere.
  bool linear() const {
    return kind != Kind::kMotion && kind != Kind::kMeasurement;
  }
};

// Orders blocks by time, a state before the biases at its time.
bool TimeOrder(const Block* a, const Block* b) {
  if (a->t != b->t) return a->t < b->t;
  return (a->kind == Block::Kind::kState) > (b->kind == Block::Kind::kState);
}

}  // namespace

Status ValidateWindowOptions(const WindowOptions& options) {
  const bool by_count = options.states > 0;
  const bool by_lag = options.lag >= 0.0;
  if (by_count == by_lag) {
    return Status::Error(
        "give the window as a number of states (>= 1) or as a lag in seconds "
        "(>= 0), exactly one of the two");
  }
  if (by_lag && !std::isfinite(options.lag)) {
    return Status::Error("the lag must be a finite number of seconds");
  }
  if (options.max_iterations < 1 || options.max_iterations > 1000) {
    return Status::Error("max_iterations must be in 1..1000");
  }
  if (!(options.linearization_tolerance > 0.0)) {
    return Status::Error("linearization_tolerance must be positive");
  }
  return Status::Ok();
}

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
  // current point (factors/state_dependent_noise.h).
  // False if it has no such noise.
  bool HoldNoise(Factor* f);
  // The window's cost at the current estimate (+infinity where a factor
  // cannot be evaluated).
  double TotalCost();

  Setup setup;
  WindowOptions options;
  Status options_status;
  int n = 0;  // state dimension
  std::vector<bool> state_angles;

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
};

SlidingWindow::Impl::Impl(const Setup& s, const WindowOptions& o)
    : setup(s), options(o), options_status(ValidateWindowOptions(o)) {
  if (!options_status.ok()) options.states = 1;  // every call reports it
  n = setup.state_dim();
  state_angles = setup.motion->AngleMask();
  auto first =
      NewBlock(Block::Kind::kState, setup.prior_t, setup.prior_mean.data(), n);
  Block* x0 = first.get();
  states.push_back(std::move(first));
  AddFactor(Factor::Kind::kPrior,
            MakeGaussianPrior(setup.prior_mean, setup.prior_cov, state_angles),
            {x0}, setup.prior_t);
  sensors.resize(setup.sensors.size());
  gated = GatedRows(static_cast<int>(setup.sensors.size()), kKeptGatedRows);
  gate_threshold.assign(setup.sensors.size(), -1.0);
  for (size_t i = 0; i < setup.sensors.size(); ++i) {
    sensors[i].loss.reset(MakeLoss(setup.sensors[i].loss));
    // The time resolution, not the batch graph's larger ct tolerances:
    // which state a row would share under those depends on the rows still
    // to come, and the window's graph must not depend on arrival order.
    sensors[i].tolerance = setup.time_resolution;
  }
  dirty = true;  // the prior's state has not been reported
}

void SlidingWindow::Impl::AddFactor(Factor::Kind kind,
                                    ceres::CostFunction* cost,
                                    std::vector<Block*> blocks, double t,
                                    const ceres::LossFunction* loss,
                                    const Measurement* row) {
  auto f = std::make_unique<Factor>();
  for (Block* b : blocks) b->dirty = true;
  f->kind = kind;
  f->cost.reset(cost);
  f->loss = loss;
  f->blocks = std::move(blocks);
  f->t = t;
  if (row != nullptr) f->row = *row;
  factors.push_back(std::move(f));
}

void SlidingWindow::Impl::RestartInterval(const Factor* split, Block* start,
                                          double start_t) {
  const Measurement later = split->row;
  Block* later_state = split->blocks[1];
  const std::vector<Block*> later_parameters(split->blocks.begin() + 2,
                                             split->blocks.end());
  RemoveFactor(split);
  AddMeasurement(later, start, start_t, later_state, later_parameters);
}

void SlidingWindow::Impl::RemoveFactor(const Factor* f) {
  auto it = std::find_if(
      factors.begin(), factors.end(),
      [f](const std::unique_ptr<Factor>& g) { return g.get() == f; });
  CHECK(it != factors.end());
  for (Block* b : f->blocks) b->dirty = true;
  factors.erase(it);
}

Factor* SlidingWindow::Impl::FindFactor(Factor::Kind kind, const Block* a,
                                        const Block* b) {
  for (auto& f : factors) {
    if (f->kind != kind || f->blocks.empty() || f->blocks[0] != a) continue;
    if (b == nullptr || (f->blocks.size() > 1 && f->blocks[1] == b)) {
      return f.get();
    }
  }
  return nullptr;
}

bool SlidingWindow::Impl::IsAnchor(const Block* state) const {
  for (const SensorState& s : sensors) {
    if (s.anchor == state) return true;
  }
  return false;
}

std::unique_ptr<Block> SlidingWindow::Impl::NewBlock(Block::Kind kind, double t,
                                                     const double* x,
                                                     int size) {
  auto b = std::make_unique<Block>();
  b->kind = kind;
  b->t = t;
  b->id = next_id++;
  b->x.assign(x, x + size);
  b->x_ref = b->x;
  return b;
}

Status SlidingWindow::Impl::Fault(const Factor& f,
                                  const std::string& what) const {
  if (f.kind == Factor::Kind::kMeasurement) {
    return Status::AtLine(options.source, f.row.line,
                          what + " for this row (sensor '" +
                              setup.sensors[f.row.sensor].name +
                              "', t=" + FormatDouble(f.row.t) + ")");
  }
  return Status::Error(options.source + ": " + what + " at " +
                       Label(*f.blocks.back()));
}

bool SlidingWindow::Impl::HoldNoise(Factor* f) {
  if (f->kind != Factor::Kind::kMotion) return false;
  auto* held = dynamic_cast<StateDependentNoise*>(f->cost.get());
  if (held == nullptr) return false;
  params.resize(f->blocks.size());
  for (size_t k = 0; k < f->blocks.size(); ++k) {
    params[k] = f->blocks[k]->x.data();
  }
  held->SetNoiseReference(params.data());
  return true;
}

double SlidingWindow::Impl::TotalCost() {
  double cost = 0.0;
  for (const auto& f : factors) {
    const int m = f->cost->num_residuals();
    params.resize(f->blocks.size());
    for (size_t k = 0; k < f->blocks.size(); ++k) {
      params[k] = f->blocks[k]->x.data();
    }
    residual.resize(m);
    if (!f->cost->Evaluate(params.data(), residual.data(), nullptr)) {
      return std::numeric_limits<double>::infinity();
    }
    cost += RobustCost(f->loss, m, residual.data());
  }
  return std::isfinite(cost) ? cost : std::numeric_limits<double>::infinity();
}

std::string SlidingWindow::Impl::Label(const Block& b) const {
  switch (b.kind) {
    case Block::Kind::kState:
      return "state at t=" + FormatDouble(b.t);
    case Block::Kind::kWalk:
      return "bias " + setup.sensors[b.sensor].name +
             " at t=" + FormatDouble(b.t);
    case Block::Kind::kBias:
      return "bias " + setup.sensors[b.sensor].name;
    case Block::Kind::kScale:
      return "scale " + setup.sensors[b.sensor].name;
  }
  return "block";
}

Eigen::VectorXd SlidingWindow::Impl::Predict(const Block& from,
                                             ceres::CostFunction* motion,
                                             double dt) {
  // The motion model's mean (factors/motion_prediction.h); where Newton's
  // method does not settle, its best point, which the solve then improves.
  MotionPrediction p;
  PredictMotion(motion, *setup.motion, from.x.data(), dt, &p);
  if (!p.x.allFinite()) {
    p.x.resize(n);
    setup.motion->propagate(from.x.data(), dt, p.x.data());
    for (int i = 0; i < n; ++i) {
      if (state_angles[i]) p.x[i] = WrapAngle(p.x[i]);
    }
  }
  return p.x;
}

Block* SlidingWindow::Impl::NearestState(double t, double tolerance) const {
  auto begin = states.begin() + first_main;
  auto it = std::lower_bound(
      begin, states.end(), t,
      [](const std::unique_ptr<Block>& s, double v) { return s->t < v; });
  Block* nearest = nullptr;
  if (it != states.end()) nearest = it->get();
  if (it != begin &&
      (nearest == nullptr || t - (*(it - 1))->t < nearest->t - t)) {
    nearest = (it - 1)->get();
  }
  if (nearest != nullptr && std::abs(nearest->t - t) <= tolerance) {
    return nearest;
  }
  return nullptr;
}

Block* SlidingWindow::Impl::FindOrInsertState(double t, double tolerance) {
  if (Block* near = NearestState(t, tolerance)) return near;
  auto begin = states.begin() + first_main;
  auto it = std::lower_bound(
      begin, states.end(), t,
      [](const std::unique_ptr<Block>& s, double v) { return s->t < v; });
  CHECK(it != begin) << "a row older than the window was not dropped";
  Block* a = (it - 1)->get();
  Block* b = it == states.end() ? nullptr : it->get();
  ceres::CostFunction* to_new = MakeMotionCost(setup, t - a->t);
  const Eigen::VectorXd x = Predict(*a, to_new, t - a->t);
  auto s = NewBlock(Block::Kind::kState, t, x.data(), n);
  Block* added = s.get();
  if (b != nullptr) {
    // Between two states: the motion factor a -> b becomes a -> s -> b.
    const Factor* ab = FindFactor(Factor::Kind::kMotion, a, b);
    CHECK(ab != nullptr);
    RemoveFactor(ab);
    AddFactor(Factor::Kind::kMotion, MakeMotionCost(setup, b->t - t),
              {added, b}, b->t);
  }
  AddFactor(Factor::Kind::kMotion, to_new, {a, added}, t);
  states.insert(it, std::move(s));
  return added;
}

Block* SlidingWindow::Impl::ConstantBlock(int sensor, bool is_scale) {
  SensorState& ss = sensors[sensor];
  std::unique_ptr<Block>& slot = is_scale ? ss.scale : ss.bias;
  if (slot != nullptr) return slot.get();
  const ParameterSpec& spec =
      is_scale ? setup.sensors[sensor].scale : setup.sensors[sensor].bias;
  slot = NewBlock(is_scale ? Block::Kind::kScale : Block::Kind::kBias, kNoTime,
                  spec.value.data(), static_cast<int>(spec.value.size()));
  slot->sensor = sensor;
  slot->fixed = !spec.estimated();
  if (spec.estimated() && spec.has_prior) {
    AddFactor(Factor::Kind::kParameterPrior,
              MakeGaussianPrior(spec.value, spec.prior_cov), {slot.get()},
              kNoTime);
  }
  return slot.get();
}

Block* SlidingWindow::Impl::WalkBlock(int sensor, double t, Block* state) {
  SensorState& ss = sensors[sensor];
  const ParameterSpec& spec = setup.sensors[sensor].bias;
  auto& walk = ss.walk;
  auto it = std::lower_bound(
      walk.begin(), walk.end(), t,
      [](const std::unique_ptr<Block>& b, double v) { return b->t < v; });
  if (it != walk.end() && (*it)->t == t) return it->get();
  Block* pred = it == walk.begin() ? nullptr : (it - 1)->get();
  Block* succ = it == walk.end() ? nullptr : it->get();
  const Block* start = pred != nullptr ? pred : succ;
  auto b = start != nullptr
               ? NewBlock(Block::Kind::kWalk, t, start->x.data(), start->size())
               : NewBlock(Block::Kind::kWalk, t, spec.value.data(),
                          static_cast<int>(spec.value.size()));
  b->sensor = sensor;
  b->state = state;
  Block* added = b.get();
  if (pred != nullptr) {
    if (succ != nullptr) {
      const Factor* ps = FindFactor(Factor::Kind::kWalk, pred, succ);
      CHECK(ps != nullptr);
      RemoveFactor(ps);
    }
    AddFactor(Factor::Kind::kWalk, MakeRandomWalkFactor(spec.q, t - pred->t),
              {pred, added}, t);
  } else if (spec.has_prior) {
    // The chain's first block carries the prior (as in the batch graph).
    if (succ != nullptr) {
      const Factor* prior =
          FindFactor(Factor::Kind::kParameterPrior, succ, nullptr);
      if (prior != nullptr) RemoveFactor(prior);
    }
    AddFactor(Factor::Kind::kParameterPrior,
              MakeGaussianPrior(spec.value, spec.prior_cov), {added}, t);
  }
  if (succ != nullptr) {
    AddFactor(Factor::Kind::kWalk, MakeRandomWalkFactor(spec.q, succ->t - t),
              {added, succ}, succ->t);
  }
  walk.insert(it, std::move(b));
  return added;
}

ceres::CostFunction* SlidingWindow::Impl::RowCost(const Measurement& m,
                                                  const Block* prev,
                                                  double start_t,
                                                  double state_t) const {
  // As the batch graph's (problems/factor_graph.cc): offsets of the row's
  // (and its interval start's) time from its states' times.
  double offset[2] = {m.t - state_t, 0.0};
  double dt = 0.0;
  if (prev != nullptr) {
    dt = m.t - start_t;
    offset[1] = offset[0];
    offset[0] = start_t - prev->t;
  }
  return MakeMeasurementCost(setup, m, dt, offset);
}

void SlidingWindow::Impl::AddMeasurement(
    const Measurement& m, Block* prev, double start_t, Block* state,
    const std::vector<Block*>& parameters) {
  std::vector<Block*> blocks;
  if (prev != nullptr) blocks.push_back(prev);
  blocks.push_back(state);
  blocks.insert(blocks.end(), parameters.begin(), parameters.end());
  AddFactor(Factor::Kind::kMeasurement, RowCost(m, prev, start_t, state->t),
            std::move(blocks), m.t, sensors[m.sensor].loss.get(), &m);
  factors.back()->start_t = prev != nullptr ? start_t : kNoTime;
}

void SlidingWindow::Impl::Drop(const Measurement& m, const std::string& why) {
  ++counters.rows_dropped;
  if (options.warn_dropped) {
    if (drop_warnings < kMaxDropWarnings) {
      LOG(WARNING) << Status::AtLine(options.source, m.line,
                                     "row at t=" + FormatDouble(m.t) + " (" +
                                         setup.sensors[m.sensor].name +
                                         ") dropped: " + why)
                          .message();
    } else if (drop_warnings == kMaxDropWarnings) {
      LOG(WARNING) << options.source << ": further dropped rows are counted, "
                   << "not logged";
    }
    ++drop_warnings;
  }
}

bool SlidingWindow::Impl::Solved(const Block* b) const {
  return b != nullptr && qr_for_gate && b->qr_step == counters.steps &&
         b->qr_index >= 0;
}

// Chi-square gating (setup key `gate`, solver/core/gate.h): the row against the
// prediction of the last step. z = [x_a, the row's free blocks but its
// state], x_a the newest solved state at or before the row's time (the
// prior's state, with the prior, before the first step); each block of z
// is
//   solved in the last step:  its estimate, and the joint covariance of all
//                             such blocks from that step's factorisation;
//   otherwise (a constant bias or scale no solved row has touched): its
//                             value and its prior (kFlatVariance without
//                             one), independent of the rest;
// a random-walk bias is its chain's newest solved block at or before the
// row's time (else its oldest solved one) plus the walk over the gap,
// q |t - t_w|. The rows pushed since the last step are not in the
// prediction. Returns true if the row passes (or is not tested: no gate,
// or an integrated sensor's interval start that the last step did not
// solve, which only a run that pushes several times per Process has).
bool SlidingWindow::Impl::PassesGate(const Measurement& m, Block* prev,
                                     double start_t, double state_t) {
  last_gate = WindowGateVerdict();
  const SensorSpec& spec = setup.sensors[m.sensor];
  if (!(spec.gate > 0.0)) return true;
  const SensorState& ss = sensors[m.sensor];
  // x_a.
  const Block* base = nullptr;
  if (counters.steps == 0) {
    base = states.front().get();  // the prior's state
  } else {
    for (auto it = states.rbegin(); it != states.rend(); ++it) {
      if ((*it)->t <= state_t && Solved(it->get())) {
        base = it->get();
        break;
      }
    }
  }
  if (base == nullptr || (counters.steps > 0 && !qr_for_gate)) return true;
  const bool from_prior = !Solved(base);
  if (prev != nullptr && prev != base && !Solved(prev)) return true;

  // The parts of z: a block (for identity), its covariance's source and the
  // value the row is evaluated at.
  struct Part {
    const Block* block = nullptr;  // nullptr: a parameter not created yet
    int qr_index = -1;             // >= 0: from the factorisation
    Eigen::MatrixXd cov;           // otherwise
    Eigen::MatrixXd extra;         // added (a random walk's gap)
    int offset = 0;
  };
  std::vector<Part> parts;
  auto add_state = [&](const Block* b) {
    Part p;
    p.block = b;
    if (from_prior && b == base) {
      p.cov = setup.prior_cov;
    } else {
      p.qr_index = b->qr_index;
    }
    parts.push_back(std::move(p));
  };
  add_state(base);
  // The row's blocks as its cost takes them: [prev,] state, bias, scale.
  std::vector<const double*> blocks;
  std::vector<bool> is_free;
  int predicted = 0;
  if (prev != nullptr) {
    blocks.push_back(prev->x.data());
    is_free.push_back(true);
    add_state(prev);
    predicted = 1;
  }
  blocks.push_back(base->x.data());  // ignored: x_t is predicted
  is_free.push_back(false);
  auto add_parameter = [&](const ParameterSpec& p, const Block* b,
                           const Eigen::MatrixXd* walk_gap) {
    const bool free = p.estimated();
    blocks.push_back(b != nullptr ? b->x.data() : p.value.data());
    is_free.push_back(free);
    if (!free) return;
    Part part;
    part.block = b;
    if (Solved(b)) {
      part.qr_index = b->qr_index;
    } else {
      part.cov = p.has_prior
                     ? p.prior_cov
                     : Eigen::MatrixXd(kFlatVariance *
                                       Eigen::MatrixXd::Identity(
                                           p.value.size(), p.value.size()));
    }
    if (walk_gap != nullptr) part.extra = *walk_gap;
    parts.push_back(std::move(part));
  };
  if (spec.bias.model == ParameterModel::kConstant) {
    add_parameter(spec.bias, ss.bias.get(), nullptr);
  } else if (spec.bias.model == ParameterModel::kRandomWalk) {
    const Block* w = nullptr;
    for (const auto& b : ss.walk) {
      if (!Solved(b.get())) continue;
      if (w == nullptr || b->t <= m.t) w = b.get();
      if (b->t > m.t) break;
    }
    Eigen::MatrixXd gap;
    if (w != nullptr) gap = spec.bias.q * std::abs(m.t - w->t);
    add_parameter(spec.bias, w, w != nullptr ? &gap : nullptr);
  }
  if (spec.scale.enabled()) add_parameter(spec.scale, ss.scale.get(), nullptr);

  // P: the solved parts' joint covariance, the others on the diagonal (a
  // part that repeats a block repeats its covariance).
  int dz = 0;
  std::vector<int> solved, solved_index;
  for (size_t i = 0; i < parts.size(); ++i) {
    parts[i].offset = dz;
    dz += parts[i].qr_index >= 0 ? qr.block_size(parts[i].qr_index)
                                 : static_cast<int>(parts[i].cov.rows());
    if (parts[i].qr_index >= 0) {
      solved.push_back(static_cast<int>(i));
      solved_index.push_back(parts[i].qr_index);
    }
  }
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(dz, dz);
  if (!solved.empty()) {
    const Eigen::MatrixXd joint = qr.JointMarginalCovariance(solved_index);
    std::vector<int> at(1, 0);
    for (int q : solved_index) at.push_back(at.back() + qr.block_size(q));
    for (size_t i = 0; i < solved.size(); ++i) {
      for (size_t j = 0; j < solved.size(); ++j) {
        const Part& a = parts[solved[i]];
        const Part& b = parts[solved[j]];
        P.block(a.offset, b.offset, at[i + 1] - at[i], at[j + 1] - at[j]) =
            joint.block(at[i], at[j], at[i + 1] - at[i], at[j + 1] - at[j]);
      }
    }
  }
  for (size_t i = 0; i < parts.size(); ++i) {
    const Part& a = parts[i];
    if (a.qr_index >= 0) continue;
    const int s = static_cast<int>(a.cov.rows());
    for (size_t j = 0; j < parts.size(); ++j) {
      const Part& b = parts[j];
      if (b.qr_index < 0 &&
          (i == j || (a.block != nullptr && a.block == b.block))) {
        P.block(a.offset, b.offset, s, s) = a.cov;
      }
    }
  }
  for (const Part& a : parts) {
    if (a.extra.size() == 0) continue;
    P.block(a.offset, a.offset, a.extra.rows(), a.extra.cols()) += a.extra;
  }

  const std::unique_ptr<ceres::CostFunction> row(
      RowCost(m, prev, start_t, state_t));
  std::unique_ptr<ceres::CostFunction> motion;
  const double dt = state_t - base->t;
  if (dt > 0.0) motion.reset(MakeMotionCost(setup, dt));
  double& threshold = gate_threshold[m.sensor];
  if (threshold < 0.0)
    threshold = GateThreshold(spec.gate, row->num_residuals());
  const GateTest test =
      TestGateAfterMotion(motion.get(), *setup.motion, dt, base->x.data(), *row,
                          blocks, predicted, is_free, P, threshold);
  last_gate.tested = true;
  last_gate.nis = test.nis;
  last_gate.threshold = test.threshold;
  last_gate.passed = test.passed;
  return test.passed;
}

Status SlidingWindow::Impl::Push(const Measurement& m) {
  FGS_RETURN_IF_ERROR(options_status);
  const double cpu_start = options.cpu_latency ? ThreadCpuSeconds() : 0.0;
  const Status status = PushRow(m);
  if (options.cpu_latency) push_cpu_seconds += ThreadCpuSeconds() - cpu_start;
  return status;
}

// A sensor's earliest row has no previous row: it opens the first interval
// and carries no factor (as in the batch graph). When a row earlier still
// arrives, it opens the interval instead, and the former opening row
// becomes a factor measuring from it.
Status SlidingWindow::Impl::OpenInterval(const Measurement& m,
                                         double tolerance) {
  SensorState& ss = sensors[m.sensor];
  const SensorSpec& spec = setup.sensors[m.sensor];
  Block* state = FindOrInsertState(m.t, tolerance);
  if (ss.has_rows) {
    Block* later = NearestState(ss.first_t, tolerance);
    if (later == nullptr) {
      Drop(m, "the first interval of sensor '" + spec.name +
                  "' has already been marginalised");
      return Status::Ok();
    }
    if (later == state) {
      return Status::AtLine(
          options.source, m.line,
          "sensor '" + spec.name + "' (" + spec.type->name +
              ") measures over an interval, and this row lies within the "
              "time resolution of the sensor's next row; rows of an "
              "integrated sensor must be further apart");
    }
    AddMeasurement(ss.first_row, state, m.t, later,
                   ParametersAt(ss.first_row.sensor, later));
  } else {
    ss.anchor = state;
    ss.last_row_t = m.t;
  }
  // The bias random walk starts at the opening row, as the batch graph's
  // chain does (its prior sits there).
  if (spec.bias.model == ParameterModel::kRandomWalk) {
    WalkBlock(m.sensor, state->t, state);
  }
  ss.has_rows = true;
  ss.first_t = m.t;
  ss.first_row = m;
  ++counters.rows_used;
  dirty = true;
  return Status::Ok();
}

std::vector<Block*> SlidingWindow::Impl::ParametersAt(int sensor,
                                                      Block* state) {
  const SensorSpec& spec = setup.sensors[sensor];
  std::vector<Block*> parameters;
  if (spec.bias.model == ParameterModel::kConstant) {
    parameters.push_back(ConstantBlock(sensor, false));
  } else if (spec.bias.model == ParameterModel::kRandomWalk) {
    parameters.push_back(WalkBlock(sensor, state->t, state));
  }
  if (spec.scale.enabled()) parameters.push_back(ConstantBlock(sensor, true));
  return parameters;
}

Status SlidingWindow::Impl::PushRow(const Measurement& m) {
  const Clock::time_point start = Clock::now();
  ++counters.rows_pushed;
  last_gate = WindowGateVerdict();
  if (m.sensor < 0 || m.sensor >= static_cast<int>(setup.sensors.size()) ||
      m.dim != setup.sensors[m.sensor].type->dim) {
    return Status::AtLine(options.source, m.line,
                          "the row's sensor or number of values does not "
                          "match the setup");
  }
  const SensorSpec& spec = setup.sensors[m.sensor];
  SensorState& ss = sensors[m.sensor];
  if (!std::isfinite(m.t) || m.t < setup.prior_t) {
    return Status::AtLine(options.source, m.line,
                          "time " + FormatDouble(m.t) +
                              " is before the prior's time " +
                              FormatDouble(setup.prior_t));
  }
  const double tolerance = ss.tolerance;
  const double oldest = states[first_main]->t;
  if (m.t < oldest - tolerance) {
    Drop(m, "older than the window's oldest state (t=" + FormatDouble(oldest) +
                ")");
    push_seconds += SecondsSince(start);
    return Status::Ok();
  }
  // Exact duplicates count the same information twice (ReadLog rejects
  // them too).
  for (const auto& f : factors) {
    if (f->kind == Factor::Kind::kMeasurement && f->row.t == m.t &&
        f->row.sensor == m.sensor && std::equal(m.y, m.y + m.dim, f->row.y)) {
      return Status::AtLine(options.source, m.line,
                            "duplicate of line " + std::to_string(f->row.line) +
                                " (same time, sensor and values)");
    }
  }
  auto empty_interval = [&]() {
    return Status::AtLine(
        options.source, m.line,
        "sensor '" + spec.name + "' (" + spec.type->name +
            ") measures over the interval since its previous row, and this "
            "row's interval is empty");
  };
  // The state the row would share, if any (else it starts one at m.t).
  const Block* shared = NearestState(m.t, tolerance);
  const double state_t = shared != nullptr ? shared->t : m.t;
  // Integrated types: the interval's start (state and time), and the later
  // row whose interval this row splits, if it arrived out of order.
  Block* prev = nullptr;
  double start_t = kNoTime;
  Factor* split = nullptr;
  if (spec.type->num_states == 2) {
    if (!ss.has_rows || m.t < ss.first_t) {
      // The sensor's earliest row so far opens its first interval.
      if (ss.has_rows && m.t == ss.first_t) return empty_interval();
      FGS_RETURN_IF_ERROR(OpenInterval(m, tolerance));
      push_seconds += SecondsSince(start);
      return Status::Ok();
    }
    if (m.t > ss.last_row_t) {
      prev = ss.anchor;
      start_t = ss.last_row_t;
    } else if (m.t == ss.last_row_t || m.t == ss.first_t) {
      return empty_interval();
    } else {
      for (auto& f : factors) {
        if (f->kind == Factor::Kind::kMeasurement &&
            f->row.sensor == m.sensor && f->row.t > m.t &&
            (split == nullptr || f->row.t < split->row.t)) {
          split = f.get();
        }
      }
      if (split == nullptr || split->start_t > m.t) {
        Drop(m, "its interval of sensor '" + spec.name +
                    "' has already been marginalised");
        push_seconds += SecondsSince(start);
        return Status::Ok();
      }
      prev = split->blocks[0];
      start_t = split->start_t;
    }
    if (start_t == m.t) return empty_interval();
    if (shared == prev || (split != nullptr && shared == split->blocks[1])) {
      return Status::AtLine(
          options.source, m.line,
          "sensor '" + spec.name + "' (" + spec.type->name +
              ") measures over an interval, and this row lies within the "
              "time resolution (" +
              FormatDouble(tolerance) +
              " s) of the state of the interval's other end; rows of an "
              "integrated sensor must be further apart");
    }
  }
  // Random-walk biases: a row before the live part of the chain would split
  // a random-walk factor that has already been marginalised.
  if (spec.bias.model == ParameterModel::kRandomWalk && ss.walk_marginalized &&
      (ss.walk.empty() || state_t < ss.walk.front()->t)) {
    Drop(m, "the bias random walk of sensor '" + spec.name +
                "' has already been marginalised there");
    push_seconds += SecondsSince(start);
    return Status::Ok();
  }

  if (!PassesGate(m, prev, start_t, state_t)) {
    ++counters.rows_gated;
    GatedRow g;
    g.row = static_cast<int>(counters.rows_pushed - 1);
    g.line = m.line;
    g.sensor = m.sensor;
    g.nis = last_gate.nis;
    g.threshold = last_gate.threshold;
    gated.Add(g);
    if (spec.type->num_states == 2) {
      // The sensor's next row measures from this row's time, as in the
      // batch graph: that interval starts at a state here. The gated row's
      // own interval carries nothing; a later row whose interval it splits
      // now measures from here.
      Block* state = FindOrInsertState(m.t, tolerance);
      if (split != nullptr) RestartInterval(split, state, m.t);
      if (!ss.has_rows || m.t > ss.last_row_t) {
        ss.anchor = state;
        ss.last_row_t = m.t;
      }
      ss.has_rows = true;
      dirty = true;
    }
    push_seconds += SecondsSince(start);
    return Status::Ok();
  }

  Block* state = FindOrInsertState(m.t, tolerance);
  AddMeasurement(m, prev, start_t, state, ParametersAt(m.sensor, state));
  // A later row whose interval this row splits now measures from here.
  if (split != nullptr) RestartInterval(split, state, m.t);
  if (spec.type->num_states == 2 && (!ss.has_rows || m.t > ss.last_row_t)) {
    ss.anchor = state;
    ss.last_row_t = m.t;
  }
  ss.has_rows = true;
  ++counters.rows_used;
  dirty = true;
  push_seconds += SecondsSince(start);
  return Status::Ok();
}

void SlidingWindow::Impl::Number(Ordering* o) {
  o->keys.clear();
  o->sizes.clear();
  for (size_t i = 0; i < o->blocks.size(); ++i) {
    Block* b = o->blocks[i];
    b->order = static_cast<int>(i);
    o->keys.push_back(b->id);
    o->sizes.push_back(b->size());
  }
}

// dx = x - x_ref (or x_ref - x with sign -1), angles wrapped.
void SlidingWindow::Impl::Offset(const Block& b, double sign,
                                 std::vector<double>* d) const {
  d->resize(b.size());
  for (int i = 0; i < b.size(); ++i) {
    double v = sign * (b.x[i] - b.x_ref[i]);
    if (b.kind == Block::Kind::kState && state_angles[i]) v = WrapAngle(v);
    (*d)[i] = v;
  }
}

Status SlidingWindow::Impl::LinearizeFactor(Factor* f) {
  Linearization& lin = f->lin;
  const int num_blocks = static_cast<int>(f->blocks.size());
  const int m = f->cost->num_residuals();
  lin.free.clear();
  params.resize(num_blocks);
  jac_ptrs.assign(num_blocks, nullptr);
  for (int k = 0; k < num_blocks; ++k) {
    params[k] = f->blocks[k]->x.data();
    if (!f->blocks[k]->fixed) lin.free.push_back(k);
  }
  lin.J.resize(lin.free.size());
  for (size_t i = 0; i < lin.free.size(); ++i) {
    const int k = lin.free[i];
    lin.J[i].resize(static_cast<size_t>(m) * f->blocks[k]->size());
    jac_ptrs[k] = lin.J[i].data();
  }
  residual.resize(m);
  auto fault = [&](const char* what) { return Fault(*f, what); };
  HoldNoise(f);
  if (!f->cost->Evaluate(params.data(), residual.data(), jac_ptrs.data())) {
    return fault("a cost could not be evaluated");
  }
  for (int i = 0; i < m; ++i) {
    if (!std::isfinite(residual[i])) return fault("a residual is not finite");
  }
  for (const auto& j : lin.J) {
    for (double v : j) {
      if (!std::isfinite(v)) return fault("a Jacobian is not finite");
    }
  }
  // rhs = r + sum_k J_k (x_ref_k - x_k).
  auto to_rhs = [&](const std::vector<std::vector<double>>& J,
                    std::vector<double>* rhs) {
    rhs->assign(residual.begin(), residual.end());
    for (size_t i = 0; i < lin.free.size(); ++i) {
      const Block& b = *f->blocks[lin.free[i]];
      Offset(b, -1.0, &dx_block);
      const int s = b.size();
      for (int row = 0; row < m; ++row) {
        double v = 0.0;
        for (int c = 0; c < s; ++c) v += J[i][row * s + c] * dx_block[c];
        (*rhs)[row] += v;
      }
    }
  };
  if (f->loss != nullptr) {
    lin.raw_J = lin.J;
    to_rhs(lin.raw_J, &lin.raw_rhs);
    double s = 0.0;
    for (int i = 0; i < m; ++i) s += residual[i] * residual[i];
    double rho[3];
    f->loss->Evaluate(s, rho);
    lin.sqrt_rho1 = std::sqrt(rho[1]);
    loss_jacobians.clear();
    loss_cols.clear();
    for (size_t i = 0; i < lin.free.size(); ++i) {
      loss_jacobians.push_back(lin.J[i].data());
      loss_cols.push_back(f->blocks[lin.free[i]]->size());
    }
    ApplyRobustLoss(*f->loss, m, residual.data(), loss_jacobians.data(),
                    loss_cols.data(), static_cast<int>(loss_jacobians.size()));
  }
  to_rhs(lin.J, &lin.rhs);
  lin.valid = true;
  for (Block* b : f->blocks) b->dirty = true;
  ++counters.relinearizations;
  return Status::Ok();
}

Status SlidingWindow::Impl::IsStale(Factor* f, bool* stale) {
  *stale = !f->lin.valid;
  if (*stale || f->linear() || f->lin.free.empty()) return Status::Ok();
  const Linearization& lin = f->lin;
  const int m = f->cost->num_residuals();
  // A noise that depends on the state moves with it: the linearisation is
  // stale too when the noise at the current point changes the residual.
  if (HoldNoise(f)) any_held_noise = true;
  params.resize(f->blocks.size());
  for (size_t k = 0; k < f->blocks.size(); ++k) {
    params[k] = f->blocks[k]->x.data();
  }
  residual.resize(m);
  if (!f->cost->Evaluate(params.data(), residual.data(), nullptr)) {
    return Fault(*f, "a cost could not be evaluated");
  }
  // What the linearisation predicts here: rhs + sum_k J_k dx_k.
  const bool robust = f->loss != nullptr;
  const auto& J = robust ? lin.raw_J : lin.J;
  predicted.assign(robust ? lin.raw_rhs.begin() : lin.rhs.begin(),
                   robust ? lin.raw_rhs.end() : lin.rhs.end());
  for (size_t i = 0; i < lin.free.size(); ++i) {
    const Block& b = *f->blocks[lin.free[i]];
    Offset(b, 1.0, &dx_block);
    const int s = b.size();
    for (int row = 0; row < m; ++row) {
      for (int c = 0; c < s; ++c)
        predicted[row] += J[i][row * s + c] * dx_block[c];
    }
  }
  double err = 0.0, sq = 0.0;
  for (int i = 0; i < m; ++i) {
    if (!std::isfinite(residual[i])) {
      return Fault(*f, "a residual is not finite");
    }
    err += (residual[i] - predicted[i]) * (residual[i] - predicted[i]);
    sq += residual[i] * residual[i];
  }
  const double tol = options.linearization_tolerance;
  *stale = err > tol * tol;
  if (robust && !*stale) {
    // The loss's weight has moved: the corrected rows scale differently.
    double rho[3];
    f->loss->Evaluate(sq, rho);
    *stale = std::abs(std::sqrt(rho[1]) - lin.sqrt_rho1) * std::sqrt(sq) > tol;
  }
  return Status::Ok();
}

void SlidingWindow::Impl::AddRowsOf(const Factor& f, WindowQr* out) {
  const Linearization& lin = f.lin;
  jac_blocks.clear();
  jac_const.clear();
  for (size_t i = 0; i < lin.free.size(); ++i) {
    jac_blocks.push_back(f.blocks[lin.free[i]]->order);
    jac_const.push_back(lin.J[i].data());
  }
  out->AddRows(static_cast<int>(jac_blocks.size()), jac_blocks.data(),
               jac_const.data(), lin.rhs.data(), f.cost->num_residuals());
}

Status SlidingWindow::Impl::Factorize(WindowQr* out, const Ordering& o,
                                      int dropped, int first_dirty,
                                      int num_marginalized, double t_limit) {
  const int keep =
      out->Begin(o.keys, o.sizes, dropped, first_dirty, num_marginalized);
  if (out == &qr) {
    counters.eliminations += static_cast<int64_t>(o.blocks.size()) - keep;
  }
  for (const auto& f : factors) {
    if (f->t > t_limit || f->lin.free.empty()) continue;
    int first = std::numeric_limits<int>::max();
    for (int k : f->lin.free) first = std::min(first, f->blocks[k]->order);
    if (first >= keep) AddRowsOf(*f, out);
  }
  int bad = 0, component = 0;
  if (!out->Factorize(&bad, &component)) {
    return Status::Error(Label(*o.blocks[bad]) +
                         " is not determined by the data and priors "
                         "(component " +
                         std::to_string(component + 1) + ")");
  }
  return Status::Ok();
}

void SlidingWindow::Impl::SetFromStep(const WindowQr& from, const Ordering& o,
                                      const Eigen::VectorXd& dx) {
  for (Block* b : o.blocks) {
    const int off = from.offset(b->order);
    for (int i = 0; i < b->size(); ++i) {
      double v = b->x_ref[i] + dx[off + i];
      if (b->kind == Block::Kind::kState && state_angles[i]) v = WrapAngle(v);
      b->x[i] = v;
    }
  }
}

// Gauss-Newton on the window's square-root form with the step controlled
// on the true cost: a step that raises the cost (or makes it non-finite) by
// more than the linearisation tolerance allows is halved until it does not,
// at most kMaxHalvings times; a step that still does not descend is not
// taken, and the window's step ends there, counted unconverged.
Status SlidingWindow::Impl::Solve() {
  constexpr int kMaxHalvings = 10;
  for (auto& f : factors) {
    if (!f->lin.valid) FGS_RETURN_IF_ERROR(LinearizeFactor(f.get()));
  }
  int dropped = qr_dropped;
  qr_dropped = -1;
  Eigen::VectorXd dx;
  double cost = TotalCost();
  std::vector<std::vector<double>> before(main.blocks.size());
  for (int it = 0;; ++it) {
    int first_dirty = static_cast<int>(main.blocks.size());
    for (int i = static_cast<int>(main.blocks.size()) - 1; i >= 0; --i) {
      if (main.blocks[i]->dirty) first_dirty = i;
      main.blocks[i]->dirty = false;
    }
    ++counters.iterations;
    FGS_RETURN_IF_ERROR(Factorize(&qr, main, dropped, first_dirty, num_leaving,
                                  std::numeric_limits<double>::infinity()));
    dropped = 0;
    qr.Step(&dx);
    if (!dx.allFinite()) return Status::Error("the step is not finite");
    for (size_t i = 0; i < main.blocks.size(); ++i) {
      before[i] = main.blocks[i]->x;
    }
    SetFromStep(qr, main, dx);
    double next = TotalCost();
    // Factors are linearised where they were last stale, each within
    // linearization_tolerance (in residual sigmas) of its true residual, so
    // near the optimum the step may raise the true cost by about
    // tolerance * |r|: a rise within that is the model's error, not a
    // failed step.
    const double slack = options.linearization_tolerance *
                         (1.0 + std::sqrt(2.0 * std::abs(cost)));
    for (int h = 0; h < kMaxHalvings && !(next <= cost + slack); ++h) {
      for (size_t i = 0; i < main.blocks.size(); ++i) {
        Block& b = *main.blocks[i];
        for (int c = 0; c < b.size(); ++c) {
          double d = b.x[c] - before[i][c];
          if (b.kind == Block::Kind::kState && state_angles[c]) {
            d = WrapAngle(d);
          }
          b.x[c] = before[i][c] + 0.5 * d;
        }
      }
      next = TotalCost();
    }
    if (!(next <= cost + slack)) {
      for (size_t i = 0; i < main.blocks.size(); ++i) {
        main.blocks[i]->x = before[i];
      }
      ++counters.unconverged_steps;
      ++counters.rejected_steps;
      break;
    }
    cost = next;
    // Relinearise what the step has made inaccurate, and solve again.
    int stale_count = 0;
    for (auto& f : factors) {
      bool stale = false;
      FGS_RETURN_IF_ERROR(IsStale(f.get(), &stale));
      if (stale) {
        FGS_RETURN_IF_ERROR(LinearizeFactor(f.get()));
        ++stale_count;
      }
    }
    if (stale_count == 0) break;
    // The cost to beat, with the noise where the stale tests moved it.
    if (any_held_noise) cost = TotalCost();
    if (it + 1 >= options.max_iterations) {
      ++counters.unconverged_steps;
      break;
    }
  }
  return Status::Ok();
}

Status SlidingWindow::Impl::SolveCeres() {
  qr_dropped = -1;
  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::vector<double*> blocks;
  for (const auto& f : factors) {
    blocks.clear();
    for (Block* b : f->blocks) blocks.push_back(b->x.data());
    HoldNoise(f.get());
    problem.AddResidualBlock(f->cost.get(),
                             const_cast<ceres::LossFunction*>(f->loss), blocks);
    for (Block* b : f->blocks) {
      if (b->fixed) problem.SetParameterBlockConstant(b->x.data());
    }
  }
  CeresSolveOptions co;
  co.max_iterations = options.max_iterations * 4;
  const ceres::Solver::Options so = CeresOptions(co);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  counters.iterations += static_cast<int64_t>(summary.iterations.size());
  if (summary.termination_type == ceres::FAILURE ||
      !std::isfinite(summary.final_cost)) {
    return Status::Error("the solver failed: " + summary.message);
  }
  if (summary.termination_type != ceres::CONVERGENCE) {
    ++counters.unconverged_steps;
  }
  for (Block* b : main.blocks) {
    if (b->kind != Block::Kind::kState) continue;
    for (int i = 0; i < n; ++i) {
      if (state_angles[i]) b->x[i] = WrapAngle(b->x[i]);
    }
  }
  // Every factor at the solution, for covariances and marginalisation.
  for (auto& f : factors) FGS_RETURN_IF_ERROR(LinearizeFactor(f.get()));
  for (Block* b : main.blocks) b->dirty = false;
  FGS_RETURN_IF_ERROR(Factorize(&qr, main, -1, 0, num_leaving,
                                std::numeric_limits<double>::infinity()));
  Eigen::VectorXd dx;
  qr.Step(&dx);
  SetFromStep(qr, main, dx);
  return Status::Ok();
}

WindowEstimate SlidingWindow::Impl::EstimateOf(const Block& state,
                                               const Eigen::MatrixXd& P) const {
  WindowEstimate e;
  e.t = state.t;
  e.x = Eigen::Map<const Eigen::VectorXd>(state.x.data(), n);
  for (int i = 0; i < n; ++i) {
    if (state_angles[i]) e.x[i] = WrapAngle(e.x[i]);
  }
  e.P = P;
  return e;
}

std::vector<const Block*> SlidingWindow::Impl::ParameterBlocksAt(
    double t) const {
  std::vector<const Block*> blocks;
  for (const SensorState& ss : sensors) {
    if (ss.bias != nullptr && !ss.bias->fixed) blocks.push_back(ss.bias.get());
    for (const auto& w : ss.walk) {
      if (w->t == t) blocks.push_back(w.get());
    }
    if (ss.scale != nullptr && !ss.scale->fixed) {
      blocks.push_back(ss.scale.get());
    }
  }
  return blocks;
}

ParameterEstimate SlidingWindow::Impl::ParameterOf(
    const Block& b, double t, const double* x, const Eigen::MatrixXd& P) const {
  const SensorSpec& spec = setup.sensors[b.sensor];
  ParameterEstimate e;
  e.t = t;
  e.sensor = spec.name;
  e.value = Eigen::Map<const Eigen::VectorXd>(x, b.size());
  if (b.kind == Block::Kind::kScale) {
    e.sensor += ":scale";
  } else {
    // As the batch smoother reports a bias: angle components wrapped.
    const uint32_t angles = BiasAngleMask(spec);
    for (int i = 0; i < b.size(); ++i) {
      if (angles & (1u << i)) e.value[i] = WrapAngle(e.value[i]);
    }
  }
  e.cov = P;
  return e;
}

Status SlidingWindow::Impl::FilteredAt(
    Block* state, WindowEstimate* estimate,
    std::vector<ParameterEstimate>* parameters) {
  // The factors whose data are no later than the state's time, and every
  // block they touch (a marginal prior may reach a later block; it then
  // enters through the prior alone, which is its marginal). A constant bias
  // or scale is reported when one of them other than its own prior touches
  // it: a row at or before t (or a marginal prior made from such rows).
  const double t = state->t;
  Ordering sub;
  std::vector<const Block*> informed;
  for (const auto& f : factors) {
    if (f->t > t) continue;
    for (Block* b : f->blocks) {
      if (!b->fixed) sub.blocks.push_back(b);
      if (f->kind != Factor::Kind::kParameterPrior) informed.push_back(b);
    }
  }
  std::sort(sub.blocks.begin(), sub.blocks.end());
  sub.blocks.erase(std::unique(sub.blocks.begin(), sub.blocks.end()),
                   sub.blocks.end());
  std::stable_sort(sub.blocks.begin(), sub.blocks.end(),
                   [](const Block* a, const Block* b) {
                     const bool ca = a->t == kNoTime, cb = b->t == kNoTime;
                     if (ca != cb) return cb;  // constants last
                     return TimeOrder(a, b);
                   });
  // Number the subset; the main factorisation's numbers come back after.
  std::vector<int> saved;
  for (Block* b : main.blocks) saved.push_back(b->order);
  for (Block* b : main.blocks) b->order = -1;
  Number(&sub);
  Status status = Factorize(&sub_qr, sub, -1, 0, 0, t);
  if (status.ok()) {
    Eigen::VectorXd dx;
    sub_qr.Step(&dx);
    *estimate = EstimateOf(*state, sub_qr.MarginalCovariance(state->order));
    const int off = sub_qr.offset(state->order);
    for (int i = 0; i < n; ++i) {
      double v = state->x_ref[i] + dx[off + i];
      if (state_angles[i]) v = WrapAngle(v);
      estimate->x[i] = v;
    }
    if (parameters != nullptr) {
      std::vector<double> x;
      for (const Block* b : ParameterBlocksAt(t)) {
        if (b->order < 0) continue;  // not in the sub-problem
        if (b->kind != Block::Kind::kWalk &&
            std::find(informed.begin(), informed.end(), b) == informed.end()) {
          continue;
        }
        const int boff = sub_qr.offset(b->order);
        x.resize(b->size());
        for (int i = 0; i < b->size(); ++i) {
          x[i] = b->x_ref[i] + dx[boff + i];
        }
        parameters->push_back(
            ParameterOf(*b, t, x.data(), sub_qr.MarginalCovariance(b->order)));
      }
    }
  }
  for (Block* b : sub.blocks) b->order = -1;
  for (size_t i = 0; i < main.blocks.size(); ++i) {
    main.blocks[i]->order = saved[i];
  }
  return status;
}

void SlidingWindow::Impl::Marginalize(const std::vector<Block*>& leaving) {
  // The prior the leaving blocks leave on the rest, in the window's
  // coordinates dx = x - x_ref: r + J (x - x_ref).
  std::vector<int> carried;
  Eigen::MatrixXd J;
  Eigen::VectorXd r;
  bool exact_copy = false;
  if (qr.CarriedRows(&carried, &J, &r, &exact_copy)) {
    std::vector<LinearFactor::Block> lblocks;
    auto f = std::make_unique<Factor>();
    f->kind = Factor::Kind::kMarginal;
    f->t = kNoTime;
    int col = 0;
    const int m = static_cast<int>(r.size());
    for (size_t c = 0; c < carried.size(); ++c) {
      Block* b = main.blocks[carried[c]];
      const int s = b->size();
      LinearFactor::Block lb;
      lb.jacobian = J.middleCols(col, s);
      lb.x0 = Eigen::Map<const Eigen::VectorXd>(b->x_ref.data(), s);
      if (b->kind == Block::Kind::kState) lb.is_angle = state_angles;
      // Its rows are exactly the carried ones.
      f->lin.free.push_back(static_cast<int>(c));
      std::vector<double> rows(static_cast<size_t>(m) * s);
      for (int i = 0; i < m; ++i) {
        for (int k = 0; k < s; ++k) rows[i * s + k] = lb.jacobian(i, k);
      }
      f->lin.J.push_back(std::move(rows));
      lblocks.push_back(std::move(lb));
      f->blocks.push_back(b);
      // The eliminations that read the carried rows are kept for the next
      // step only if these rows are those very rows.
      if (!exact_copy) b->dirty = true;
      col += s;
    }
    f->lin.rhs.assign(r.data(), r.data() + m);
    f->lin.valid = true;
    f->cost = std::make_unique<LinearFactor>(std::move(lblocks), r);
    factors.push_back(std::move(f));
  }
  auto is_leaving = [&](const Block* b) {
    return std::find(leaving.begin(), leaving.end(), b) != leaving.end();
  };
  // The leaving blocks are freed below: nothing may point at them after.
  main.blocks.erase(
      std::remove_if(main.blocks.begin(), main.blocks.end(), is_leaving),
      main.blocks.end());
  factors.erase(std::remove_if(factors.begin(), factors.end(),
                               [&](const std::unique_ptr<Factor>& f) {
                                 for (const Block* b : f->blocks) {
                                   if (is_leaving(b)) return true;
                                 }
                                 return false;
                               }),
                factors.end());
  for (SensorState& ss : sensors) {
    for (auto& w : ss.walk) {
      if (w->state != nullptr && is_leaving(w->state)) w->state = nullptr;
    }
    const size_t before = ss.walk.size();
    ss.walk.erase(std::remove_if(ss.walk.begin(), ss.walk.end(),
                                 [&](const std::unique_ptr<Block>& w) {
                                   return is_leaving(w.get());
                                 }),
                  ss.walk.end());
    if (ss.walk.size() != before) ss.walk_marginalized = true;
  }
  const size_t before = states.size();
  states.erase(std::remove_if(states.begin(), states.end(),
                              [&](const std::unique_ptr<Block>& s) {
                                return is_leaving(s.get());
                              }),
               states.end());
  counters.states_marginalized += static_cast<int64_t>(before - states.size());
}

Status SlidingWindow::Impl::Process() {
  filtered.clear();
  departed.clear();
  filtered_parameters.clear();
  departed_parameters.clear();
  FGS_RETURN_IF_ERROR(options_status);
  if (!dirty) return Status::Ok();
  const double cpu_start = options.cpu_latency ? ThreadCpuSeconds() : 0.0;
  const Status status = ProcessStep();
  if (status.ok() && options.cpu_latency) {
    cpu_latency.Add(push_cpu_seconds + ThreadCpuSeconds() - cpu_start);
  }
  push_cpu_seconds = 0.0;
  return status;
}

Status SlidingWindow::Impl::ProcessStep() {
  const Clock::time_point start = Clock::now();
  qr_for_gate = false;
  const int num = static_cast<int>(states.size());
  const double newest_t = states.back()->t;
  // The window after this step: states [new_first, num).
  int new_first = first_main;
  if (options.lag >= 0.0) {
    while (new_first < num - 1 &&
           states[new_first]->t < newest_t - options.lag) {
      ++new_first;
    }
  } else {
    new_first = std::max(first_main, num - options.states);
  }
  const double window_start = states[new_first]->t;
  // What is marginalised: the states before the window that no pending
  // interval starts at, and the random-walk blocks whose state has gone,
  // except each chain's newest.
  std::vector<Block*> leaving;
  for (int i = 0; i < new_first; ++i) {
    if (!IsAnchor(states[i].get())) leaving.push_back(states[i].get());
  }
  for (SensorState& ss : sensors) {
    for (size_t k = 0; k + 1 < ss.walk.size(); ++k) {
      Block* w = ss.walk[k].get();
      if (w->state == nullptr || w->state->t < window_start) {
        leaving.push_back(w);
      }
    }
  }
  std::sort(leaving.begin(), leaving.end(), TimeOrder);
  // The elimination order: the leaving blocks; the window's states, each
  // followed by the random-walk bias states at its time; the blocks that
  // outlive the window (pending interval starts, each chain's newest bias
  // state) and the constant biases and scales, as a border. With the border
  // last, the order of the blocks that stay does not change from one step to
  // the next, so the previous step's eliminations can be kept.
  main.blocks = leaving;
  std::vector<Block*> in_window, border;
  auto is_leaving = [&](const Block* b) {
    return std::find(leaving.begin(), leaving.end(), b) != leaving.end();
  };
  for (auto& s : states) {
    if (is_leaving(s.get())) continue;
    (s->t >= window_start ? in_window : border).push_back(s.get());
  }
  for (SensorState& ss : sensors) {
    for (auto& w : ss.walk) {
      if (is_leaving(w.get())) continue;
      const bool inside = w->state != nullptr && w->state->t >= window_start;
      (inside ? in_window : border).push_back(w.get());
    }
  }
  std::sort(in_window.begin(), in_window.end(), TimeOrder);
  std::sort(border.begin(), border.end(), TimeOrder);
  main.blocks.insert(main.blocks.end(), in_window.begin(), in_window.end());
  main.blocks.insert(main.blocks.end(), border.begin(), border.end());
  for (SensorState& ss : sensors) {
    for (Block* c : {ss.bias.get(), ss.scale.get()}) {
      if (c != nullptr && !c->fixed) main.blocks.push_back(c);
    }
  }
  Number(&main);
  num_leaving = static_cast<int>(leaving.size());

  if (options.solver == WindowOptions::Solver::kCeres) {
    FGS_RETURN_IF_ERROR(SolveCeres());
  } else {
    FGS_RETURN_IF_ERROR(Solve());
  }

  // The newest state's filtered estimate, and those of states completed
  // since the last report (inserted by out-of-order rows).
  // (newest is refreshed even when its time was reported before: a second
  // Process() at the same time has used more rows.)
  Block* last = states.back().get();
  newest = EstimateOf(*last, qr.MarginalCovariance(last->order));
  has_newest = true;
  std::vector<ParameterEstimate>* parameters =
      options.parameter_estimates ? &filtered_parameters : nullptr;
  for (auto& s : states) {
    if (s->t <= reported_t) continue;
    WindowEstimate e;
    if (s.get() == last) {
      e = newest;
      // Every bias and scale block of the window is in this step's
      // factorisation, and every constant one a row has informed.
      if (parameters != nullptr) {
        for (const Block* b : ParameterBlocksAt(last->t)) {
          parameters->push_back(ParameterOf(*b, last->t, b->x.data(),
                                            qr.MarginalCovariance(b->order)));
        }
      }
    } else {
      FGS_RETURN_IF_ERROR(FilteredAt(s.get(), &e, parameters));
    }
    filtered.push_back(std::move(e));
  }
  reported_t = last->t;
  // The states leaving the window: the fixed-lag smoothed estimates.
  for (int i = first_main; i < new_first; ++i) {
    departed.push_back(
        EstimateOf(*states[i], qr.MarginalCovariance(states[i]->order)));
  }
  if (options.parameter_estimates) {
    for (const Block* b : leaving) {
      if (b->kind != Block::Kind::kWalk) continue;
      departed_parameters.push_back(
          ParameterOf(*b, b->t, b->x.data(), qr.MarginalCovariance(b->order)));
    }
  }

  if (!leaving.empty()) Marginalize(leaving);
  qr_dropped = num_leaving;
  first_main = 0;
  while (states[first_main]->t < window_start) ++first_main;
  ++counters.steps;
  // The gate's covariances come from this step's factorisation.
  for (Block* b : main.blocks) {
    b->qr_index = b->order;
    b->qr_step = counters.steps;
    b->order = -1;
  }
  qr_for_gate = true;
  main.blocks.clear();
  dirty = false;
  latency.Add(push_seconds + SecondsSince(start));
  push_seconds = 0.0;
  return Status::Ok();
}

Status SlidingWindow::Impl::WindowEstimates(
    std::vector<WindowEstimate>* estimates,
    std::vector<ParameterEstimate>* parameters) {
  estimates->clear();
  if (parameters != nullptr) parameters->clear();
  FGS_RETURN_IF_ERROR(options_status);
  Ordering all;
  for (auto& s : states) all.blocks.push_back(s.get());
  for (SensorState& ss : sensors) {
    for (auto& w : ss.walk) all.blocks.push_back(w.get());
  }
  std::sort(all.blocks.begin(), all.blocks.end(), TimeOrder);
  for (SensorState& ss : sensors) {
    for (Block* c : {ss.bias.get(), ss.scale.get()}) {
      if (c != nullptr && !c->fixed) all.blocks.push_back(c);
    }
  }
  Number(&all);
  Status status = Status::Ok();
  for (auto& f : factors) {
    if (!f->lin.valid && status.ok()) status = LinearizeFactor(f.get());
  }
  if (status.ok()) {
    status = Factorize(&final_qr, all, -1, 0, 0,
                       std::numeric_limits<double>::infinity());
  }
  if (status.ok()) {
    Eigen::VectorXd dx;
    final_qr.Step(&dx);
    for (size_t i = first_main; i < states.size(); ++i) {
      const Block& s = *states[i];
      WindowEstimate e = EstimateOf(s, final_qr.MarginalCovariance(s.order));
      const int off = final_qr.offset(s.order);
      for (int c = 0; c < n; ++c) {
        double v = s.x_ref[c] + dx[off + c];
        if (state_angles[c]) v = WrapAngle(v);
        e.x[c] = v;
      }
      estimates->push_back(std::move(e));
    }
    if (parameters != nullptr) {
      // By sensor: its random-walk bias states, its constant bias, its
      // scale (constants at the prior's time, as fgs_smooth writes them).
      std::vector<double> x;
      for (SensorState& ss : sensors) {
        std::vector<const Block*> blocks;
        for (const auto& w : ss.walk) blocks.push_back(w.get());
        for (const Block* c : {ss.bias.get(), ss.scale.get()}) {
          if (c != nullptr && !c->fixed) blocks.push_back(c);
        }
        for (const Block* b : blocks) {
          const int off = final_qr.offset(b->order);
          x.resize(b->size());
          for (int i = 0; i < b->size(); ++i) x[i] = b->x_ref[i] + dx[off + i];
          const double t = b->kind == Block::Kind::kWalk ? b->t : setup.prior_t;
          parameters->push_back(ParameterOf(
              *b, t, x.data(), final_qr.MarginalCovariance(b->order)));
        }
      }
    }
  }
  for (Block* b : all.blocks) b->order = -1;
  return status;
}

SlidingWindow::SlidingWindow(const Setup& setup, const WindowOptions& options)
    : impl_(std::make_unique<Impl>(setup, options)) {}
SlidingWindow::~SlidingWindow() = default;

Status SlidingWindow::Push(const Measurement& row) { return impl_->Push(row); }
Status SlidingWindow::Process() { return impl_->Process(); }
const std::vector<WindowEstimate>& SlidingWindow::filtered() const {
  return impl_->filtered;
}
const std::vector<WindowEstimate>& SlidingWindow::departed() const {
  return impl_->departed;
}
bool SlidingWindow::has_newest() const { return impl_->has_newest; }
const WindowEstimate& SlidingWindow::newest() const { return impl_->newest; }
Status SlidingWindow::WindowEstimates(
    std::vector<WindowEstimate>* estimates,
    std::vector<ParameterEstimate>* parameters) {
  return impl_->WindowEstimates(estimates, parameters);
}
const std::vector<ParameterEstimate>& SlidingWindow::filtered_parameters()
    const {
  return impl_->filtered_parameters;
}
const std::vector<ParameterEstimate>& SlidingWindow::departed_parameters()
    const {
  return impl_->departed_parameters;
}
double SlidingWindow::newest_time() const { return impl_->states.back()->t; }
double SlidingWindow::oldest_time() const {
  return impl_->states[impl_->first_main]->t;
}
int SlidingWindow::num_states() const {
  return static_cast<int>(impl_->states.size()) - impl_->first_main;
}
const WindowCounters& SlidingWindow::counters() const {
  return impl_->counters;
}
const WindowGateVerdict& SlidingWindow::last_gate() const {
  return impl_->last_gate;
}
const GatedRows& SlidingWindow::gated() const { return impl_->gated; }
const LatencyHistogram& SlidingWindow::latency() const {
  return impl_->latency;
}
const LatencyHistogram& SlidingWindow::cpu_latency() const {
  return impl_->cpu_latency;
}

}  // namespace fgs
