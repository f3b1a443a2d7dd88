#include "solver/initializer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "factors/angles.h"
#include "factors/motion_prediction.h"
#include "solver/core/gate.h"
#include "solver/filter_layout.h"
#include "solver/filter_update.h"
#include "solver/start_position.h"

namespace fgs {
namespace {

// One vector or matrix of a fixed size per state, in one array: one
// allocation, not five per state.
class PerState {
 public:
  // Left uninitialised: Forward writes each entry that Backward reads
  // (every state's filtered entry, the predicted ones from state 1 on)
  // before it is read, and zeroing it first is a pass over every page.
  void Resize(int states, int rows, int cols) {
    rows_ = rows;
    cols_ = cols;
    data_.reset(new double[static_cast<size_t>(states) * rows * cols]);
  }
  Eigen::Map<Eigen::MatrixXd> operator[](int k) {
    return {&data_[static_cast<size_t>(k) * rows_ * cols_], rows_, cols_};
  }
  Eigen::Map<const Eigen::MatrixXd> operator[](int k) const {
    return {&data_[static_cast<size_t>(k) * rows_ * cols_], rows_, cols_};
  }

 private:
  int rows_ = 0, cols_ = 0;
  std::unique_ptr<double[]> data_;
};

class Filter {
 public:
  // fix: a position for the first state after the prior (start_position.h),
  // or null.
  explicit Filter(FactorGraph* graph, const PositionFix* fix = nullptr)
      : graph_(*graph), layout_(graph), update_(layout_, *graph), fix_(fix) {}

  // Runs over the states, or those up to `until` only (then *nll, if
  // given, receives the rows' predictive negative log-likelihood).
  void Forward(bool keep_for_smoothing, std::vector<GatedMeasurement>* gated,
               InitializerStats* stats, double until = kAll,
               double* nll = nullptr);
  static constexpr double kAll = std::numeric_limits<double>::infinity();
  void Backward();

 private:
  void Predict(int k);
  // A linear update of the position by the fix.
  void ApplyFix();
  // The rows of a gated sensor at this state that fail their gate.
  void Gate(size_t first, size_t last, std::vector<int>* rows,
            std::vector<GatedMeasurement>* gated);
  void ResetClones(size_t first, size_t last);
  // sum (r^T S^-1 r + log det S) / 2 of the rows at the prediction.
  double PredictiveNll(const std::vector<int>& rows) const;
  void Store(int k);
  void WrapDyn(Eigen::VectorXd* z) const;

  FactorGraph& graph_;
  FilterLayout layout_;
  FilterUpdate update_;
  const PositionFix* fix_;
  Eigen::VectorXd s_;
  Eigen::MatrixXd P_;
  std::vector<double> gate_threshold_;
  // For the backward pass, per state: the [x, walks] part of the filtered
  // and the predicted estimate, and the state transition into it.
  bool keep_ = false;
  PerState filtered_s_, predicted_s_, filtered_P_, predicted_P_, transition_;
  // Scratch of Predict.
  MotionPrediction prediction_;
  Eigen::VectorXd x_;
  Eigen::MatrixXd FP_;
  // Scratch of Gate.
  Eigen::VectorXd gate_r_;
  Eigen::MatrixXd gate_J_;
};

void Filter::WrapDyn(Eigen::VectorXd* z) const {
  for (int i = 0; i < layout_.n(); ++i) {
    if (graph_.motion->IsAngle(i)) (*z)[i] = WrapAngle((*z)[i]);
  }
}

void Filter::Predict(int k) {
  const int n = layout_.n();
  const double dt = graph_.times[k] - graph_.times[k - 1];
  ceres::CostFunction* motion =
      graph_.problem->residual(graph_.motion_residuals[k - 1]).cost.get();
  MotionPrediction& p = prediction_;
  x_ = s_.head(n);
  const Eigen::VectorXd& x = x_;
  // Not converged but finite: the best prediction found, with its own F
  // and Q, is still far better than an identity with a unit Q.
  if (!PredictMotion(motion, *graph_.motion, x.data(), dt, &p) &&
      !(p.x.allFinite() && p.F.allFinite() && p.Q.allFinite() &&
        p.F.rows() == n && p.Q.rows() == n)) {
    // Keep going from the mean motion (a state the cost cannot be
    // evaluated at is absurd; the batch solve names it).
    p.x.resize(n);
    graph_.motion->propagate(x.data(), dt, p.x.data());
    if (!p.x.allFinite()) p.x = x;
    p.F = Eigen::MatrixXd::Identity(n, n);
    p.Q = Eigen::MatrixXd::Identity(n, n) * dt;
  }
  s_.head(n) = p.x;
  const int d = layout_.dim();
  FP_.noalias() = p.F * P_.topRows(n);
  P_.topLeftCorner(n, n).noalias() = FP_.leftCols(n) * p.F.transpose();
  P_.topLeftCorner(n, n) += p.Q;
  if (d > n) {
    P_.topRightCorner(n, d - n) = FP_.rightCols(d - n);
    P_.bottomLeftCorner(d - n, n) = P_.topRightCorner(n, d - n).transpose();
  }
  // Random walks step to the block of this state, over the time since
  // their last block.
  for (FilterLayout::Walk& w : layout_.walks()) {
    const SensorBlocks& b = graph_.sensors[w.sensor];
    const int next = w.block_index + 1;
    if (next >= b.num_bias_blocks() || b.bias_state[next] != k) continue;
    P_.block(w.offset, w.offset, w.size, w.size) +=
        w.q * (b.bias_times[next] - b.bias_times[w.block_index]);
    w.block_index = next;
  }
  if (keep_) {
    const int dyn = layout_.dyn_dim();
    predicted_s_[k].col(0) = s_.head(dyn);
    predicted_P_[k] = P_.topLeftCorner(dyn, dyn);
    transition_[k] = p.F;
  }
}

void Filter::Gate(size_t first, size_t last, std::vector<int>* rows,
                  std::vector<GatedMeasurement>* gated) {
  rows->clear();
  for (size_t e = first; e < last; ++e) {
    const MeasurementEntry& m = graph_.measurements[e];
    const double gate = graph_.sensors[m.sensor].gate;
    if (!(gate > 0.0)) {
      rows->push_back(static_cast<int>(e));
      continue;
    }
    const int me = graph_.problem->residual(m.residual).cost->num_residuals();
    double& threshold = gate_threshold_[m.sensor];
    if (threshold < 0.0) threshold = GateThreshold(gate, me);
    gate_r_.resize(me);
    gate_J_.resize(me, layout_.dim());
    GateTest test;
    test.passed = false;
    test.nis = std::numeric_limits<double>::infinity();
    test.threshold = threshold;
    if (layout_.EvaluateRow(m, s_, gate_r_.data(), gate_J_)) {
      test = TestGate(gate_r_, gate_J_, P_, threshold);
    }
    if (test.passed) {
      rows->push_back(static_cast<int>(e));
    } else if (gated != nullptr) {
      gated->push_back({static_cast<int>(e), test.nis, test.threshold});
    }
  }
}

void Filter::ResetClones(size_t first, size_t last) {
  const int n = layout_.n();
  for (size_t e = first; e < last; ++e) {
    const MeasurementEntry& m = graph_.measurements[e];
    if (m.prev_state < 0) continue;
    const int c = layout_.clone_of(m.sensor);
    s_.segment(c, n) = s_.head(n);
    P_.middleRows(c, n) = P_.topRows(n);
    P_.middleCols(c, n) = P_.leftCols(n);
  }
}

void Filter::Store(int k) {
  const int n = layout_.n();
  Eigen::Map<Eigen::VectorXd>(graph_.state(k), n) = s_.head(n);
  for (const FilterLayout::Walk& w : layout_.walks()) {
    SensorBlocks& b = graph_.sensors[w.sensor];
    if (b.bias_state[w.block_index] != k) continue;
    Eigen::Map<Eigen::VectorXd>(b.bias(w.block_index), w.size) =
        s_.segment(w.offset, w.size);
  }
  if (keep_) {
    const int dyn = layout_.dyn_dim();
    filtered_s_[k].col(0) = s_.head(dyn);
    filtered_P_[k] = P_.topLeftCorner(dyn, dyn);
  }
}

double Filter::PredictiveNll(const std::vector<int>& rows) const {
  double nll = 0.0;
  for (int e : rows) {
    const MeasurementEntry& m = graph_.measurements[e];
    const int me = graph_.problem->residual(m.residual).cost->num_residuals();
    Eigen::VectorXd r(me);
    Eigen::MatrixXd J(me, layout_.dim());
    if (!layout_.EvaluateRow(m, s_, r.data(), J)) {
      return std::numeric_limits<double>::infinity();
    }
    Eigen::MatrixXd S = J * P_ * J.transpose();
    S.diagonal().array() += 1.0;
    const Eigen::LLT<Eigen::MatrixXd> llt(S);
    if (llt.info() != Eigen::Success) {
      return std::numeric_limits<double>::infinity();
    }
    const Eigen::MatrixXd L = llt.matrixL();
    nll += 0.5 * L.triangularView<Eigen::Lower>().solve(r).squaredNorm() +
           L.diagonal().array().log().sum();
  }
  return nll;
}

void Filter::Forward(bool keep_for_smoothing,
                     std::vector<GatedMeasurement>* gated,
                     InitializerStats* stats, double until, double* nll) {
  const int n = layout_.n();
  const int num_states = graph_.num_states();
  keep_ = keep_for_smoothing;
  if (keep_) {
    const int dyn = layout_.dyn_dim();
    filtered_s_.Resize(num_states, dyn, 1);
    predicted_s_.Resize(num_states, dyn, 1);
    filtered_P_.Resize(num_states, dyn, dyn);
    predicted_P_.Resize(num_states, dyn, dyn);
    transition_.Resize(num_states, n, n);
  }
  gate_threshold_.assign(graph_.sensors.size(), -1.0);
  s_ = Eigen::VectorXd::Zero(layout_.s_dim());
  s_.head(n) = Eigen::Map<const Eigen::VectorXd>(graph_.state(0), n);
  for (const FilterLayout::Walk& w : layout_.walks()) {
    s_.segment(w.offset, w.size) = Eigen::Map<const Eigen::VectorXd>(
        graph_.sensors[w.sensor].bias(0), w.size);
  }
  for (size_t sensor = 0; sensor < graph_.sensors.size(); ++sensor) {
    const int c = layout_.clone_of(static_cast<int>(sensor));
    if (c >= 0) s_.segment(c, n) = s_.head(n);
  }
  P_ = layout_.InitialCovariance();
  std::vector<int> rows;
  FilterUpdate::Result result;
  size_t next = 0;
  if (nll != nullptr) *nll = 0.0;
  for (int k = 0; k < num_states && graph_.times[k] <= until; ++k) {
    const size_t first = next;
    while (next < graph_.measurements.size() &&
           graph_.measurements[next].state == k) {
      ++next;
    }
    if (k > 0) Predict(k);
    if (k == 1 && fix_ != nullptr) ApplyFix();
    Gate(first, next, &rows, gated);
    if (nll != nullptr) *nll += PredictiveNll(rows);
    if (!rows.empty()) {
      update_.Update(rows, &s_, &P_, &result);
      if (stats != nullptr) {
        stats->rows_used += static_cast<int64_t>(result.used.size());
        stats->rows_held_back += static_cast<int64_t>(result.held_back.size());
      }
    }
    ResetClones(first, next);
    Store(k);
  }
}

void Filter::ApplyFix() {
  const int d = layout_.dim();
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2, d);
  H(0, 0) = H(1, 1) = 1.0;
  const Eigen::Matrix2d S = H * P_ * H.transpose() + fix_->cov;
  const Eigen::MatrixXd K = P_ * H.transpose() * S.inverse();
  const Eigen::Vector2d innovation = fix_->p - s_.head<2>();
  const Eigen::VectorXd s = s_ + K * innovation;
  const Eigen::MatrixXd P = P_ - K * H * P_;
  if (!s.allFinite() || !P.allFinite()) return;
  s_ = s;
  P_ = 0.5 * (P + P.transpose());
}

void Filter::Backward() {
  // RTS over [x, walks]; the transition is diag(F, I):
  //   z_k += P_k Phi^T (P-_{k+1})^-1 (zs_{k+1} - z-_{k+1}).
  const int n = layout_.n();
  const int dyn = layout_.dyn_dim();
  const int num_states = graph_.num_states();
  std::vector<int> walk_block(layout_.walks().size());
  for (size_t w = 0; w < walk_block.size(); ++w) {
    walk_block[w] =
        graph_.sensors[layout_.walks()[w].sensor].num_bias_blocks() - 1;
  }
  auto store = [&](int k, const Eigen::VectorXd& z) {
    Eigen::Map<Eigen::VectorXd>(graph_.state(k), n) = z.head(n);
    for (size_t w = 0; w < walk_block.size(); ++w) {
      const FilterLayout::Walk& walk = layout_.walks()[w];
      SensorBlocks& b = graph_.sensors[walk.sensor];
      for (int& j = walk_block[w]; j >= 0 && b.bias_state[j] >= k; --j) {
        Eigen::Map<Eigen::VectorXd>(b.bias(j), walk.size) =
            z.segment(walk.offset, walk.size);
      }
    }
  };
  Eigen::VectorXd zs = filtered_s_[num_states - 1].col(0);
  store(num_states - 1, zs);
  Eigen::MatrixXd phi = Eigen::MatrixXd::Identity(dyn, dyn);
  Eigen::LDLT<Eigen::MatrixXd> ldlt(dyn);
  Eigen::VectorXd diff(dyn), gain(dyn), smoothed(dyn);
  for (int k = num_states - 2; k >= 0; --k) {
    diff = zs - predicted_s_[k + 1].col(0);
    WrapDyn(&diff);
    phi.topLeftCorner(n, n) = transition_[k + 1];
    ldlt.compute(predicted_P_[k + 1]);
    ldlt.solveInPlace(diff);
    gain.noalias() = phi.transpose() * diff;
    smoothed = filtered_s_[k].col(0);
    smoothed.noalias() += filtered_P_[k] * gain;
    if (!smoothed.allFinite()) smoothed = filtered_s_[k].col(0);
    WrapDyn(&smoothed);
    store(k, smoothed);
    zs.swap(smoothed);
  }
}

// A state that is not finite is the mean motion from the one before.
void MakeFinite(FactorGraph* graph) {
  const int n = graph->dim;
  for (int k = 0; k < graph->num_states(); ++k) {
    Eigen::Map<Eigen::VectorXd> x(graph->state(k), n);
    if (x.allFinite()) continue;
    if (k == 0) {
      x = graph->setup->prior_mean;
    } else {
      graph->motion->propagate(graph->state(k - 1),
                               graph->times[k] - graph->times[k - 1], x.data());
    }
  }
  for (SensorBlocks& b : graph->sensors) {
    if (b.bias_model != ParameterModel::kRandomWalk) continue;
    for (int j = 0; j < b.num_bias_blocks(); ++j) {
      Eigen::Map<Eigen::VectorXd> v(b.bias(j), b.bias_dim);
      if (!v.allFinite()) v.setZero();
    }
  }
}

// The prior's angles that are too uncertain to linearise (a heading known
// to a radian): the filter's start there is chosen among kHypotheses
// values around the circle, by the likelihood of the first
// kHypothesisSeconds of rows, with the prior's own density. A filter
// started 180 degrees off never finds its way back (its prediction is
// linearised at the wrong heading).
constexpr double kUncertainAngleStd = 0.5;
constexpr int kHypotheses = 8;
constexpr double kHypothesisSeconds = 30.0;

// Returns whether *fix was set.
bool ChooseStartAndAngles(FactorGraph* graph, PositionFix* fix) {
  const Setup& setup = *graph->setup;
  // The angles' uncertainty where the data begin: the prior's, carried by
  // the motion model to the first state after it (a prior long before the
  // first row, as a calibrated setup applied to a later drive has, knows
  // the heading there hardly at all).
  Eigen::MatrixXd P = setup.prior_cov;
  if (graph->num_states() > 1) {
    MotionPrediction p;
    ceres::CostFunction* motion =
        graph->problem->residual(graph->motion_residuals[0]).cost.get();
    if (PredictMotion(motion, *graph->motion, graph->state(0),
                      graph->times[1] - graph->times[0], &p) &&
        p.F.allFinite() && p.Q.allFinite()) {
      P = p.F * P * p.F.transpose() + p.Q;
    }
  }
  const bool has_fix =
      StartPositionFromRanges(*graph, P.topLeftCorner<2, 2>(), fix);
  const PositionFix* start_fix = has_fix ? fix : nullptr;
  for (int c = 0; c < graph->dim; ++c) {
    const double var = P(c, c);
    if (!graph->motion->IsAngle(c) ||
        !(var > kUncertainAngleStd * kUncertainAngleStd)) {
      continue;
    }
    const double mean = setup.prior_mean[c];
    // The first kHypothesisSeconds of data (after the prior's time).
    const double until =
        graph->times[std::min(1, graph->num_states() - 1)] + kHypothesisSeconds;
    double best = mean, best_score = std::numeric_limits<double>::infinity();
    for (int h = 0; h < kHypotheses; ++h) {
      const double offset = WrapAngle(kTwoPi * h / kHypotheses);
      graph->state(0)[c] = WrapAngle(mean + offset);
      Filter filter(graph, start_fix);
      double nll = 0.0;
      filter.Forward(false, nullptr, nullptr, until, &nll);
      const double score = nll + 0.5 * offset * offset / var;
      if (score < best_score) {
        best_score = score;
        best = WrapAngle(mean + offset);
      }
    }
    graph->state(0)[c] = best;
  }
  return has_fix;
}

}  // namespace

void InitializeStates(InitialGuess guess, FactorGraph* graph,
                      std::vector<GatedMeasurement>* gated,
                      InitializerStats* stats) {
  if (gated != nullptr) gated->clear();
  const int n = graph->dim;
  const bool any_gate =
      std::any_of(graph->sensors.begin(), graph->sensors.end(),
                  [](const SensorBlocks& b) { return b.gate > 0.0; });
  if (guess == InitialGuess::kPrior) {
    if (gated != nullptr && any_gate) {
      // The gate needs the filter's predictions.
      Filter filter(graph);
      filter.Forward(false, gated, nullptr);
    }
    for (int k = 0; k < graph->num_states(); ++k) {
      Eigen::Map<Eigen::VectorXd>(graph->state(k), n) =
          graph->setup->prior_mean;
    }
    for (size_t s = 0; s < graph->sensors.size(); ++s) {
      SensorBlocks& b = graph->sensors[s];
      if (b.bias_model != ParameterModel::kRandomWalk) continue;
      for (int j = 0; j < b.num_bias_blocks(); ++j) {
        Eigen::Map<Eigen::VectorXd>(b.bias(j), b.bias_dim) =
            graph->setup->sensors[s].bias.value;
      }
    }
    return;
  }
  PositionFix fix;
  const bool has_fix = ChooseStartAndAngles(graph, &fix);
  Filter filter(graph, has_fix ? &fix : nullptr);
  filter.Forward(guess == InitialGuess::kSmoother, gated, stats);
  if (guess == InitialGuess::kSmoother) filter.Backward();
  MakeFinite(graph);
}

}  // namespace fgs
