#include "solver/initializer.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "factors/angles.h"
#include "glog/logging.h"

namespace fgs {
namespace {

using RowMajorJ =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Evaluates a cost and the Jacobians that jacobians[] asks for (row-major,
// num_residuals x block size), the blocks held at the values their pointers
// hold. False if the cost fails or anything asked for is not finite.
bool EvaluateCost(const ceres::CostFunction& cost, double const* const* blocks,
                  double* r, double** jacobians) {
  const int m = cost.num_residuals();
  if (!cost.Evaluate(blocks, r, jacobians)) return false;
  if (!Eigen::Map<const Eigen::VectorXd>(r, m).allFinite()) return false;
  const std::vector<int32_t>& sizes = cost.parameter_block_sizes();
  for (size_t b = 0; b < sizes.size(); ++b) {
    if (jacobians != nullptr && jacobians[b] != nullptr &&
        !Eigen::Map<const Eigen::VectorXd>(jacobians[b], m * sizes[b])
             .allFinite()) {
      return false;
    }
  }
  return true;
}

// S = L L^T in place, S symmetric positive definite, m x m column-major (the
// lower triangle is read and overwritten with L). False if a pivot is not
// positive (or not finite). Plain loops: S is small (the rows at one time)
// and this runs at every state.
bool CholeskyInPlace(int m, double* s) {
  for (int j = 0; j < m; ++j) {
    double d = s[j + j * m];
    for (int k = 0; k < j; ++k) d -= s[j + k * m] * s[j + k * m];
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    d = std::sqrt(d);
    s[j + j * m] = d;
    for (int i = j + 1; i < m; ++i) {
      double v = s[i + j * m];
      for (int k = 0; k < j; ++k) v -= s[i + k * m] * s[j + k * m];
      s[i + j * m] = v / d;
    }
  }
  return true;
}

// B = (L L^T)^-1 B in place, L from CholeskyInPlace (m x m), B m x c
// column-major with leading dimension m.
void CholeskySolveInPlace(int m, const double* l, int c, double* b) {
  for (int col = 0; col < c; ++col) {
    double* x = b + static_cast<size_t>(col) * m;
    for (int i = 0; i < m; ++i) {  // L y = b
      double v = x[i];
      for (int k = 0; k < i; ++k) v -= l[i + k * m] * x[k];
      x[i] = v / l[i + i * m];
    }
    for (int i = m - 1; i >= 0; --i) {  // L^T x = y
      double v = x[i];
      for (int k = i + 1; k < m; ++k) v -= l[k + i * m] * x[k];
      x[i] = v / l[i + i * m];
    }
  }
}

// The covariance (L^T L)^-1 of a whitened linear cost's block.
Eigen::MatrixXd CovarianceOf(const ceres::CostFunction& cost,
                             double const* const* blocks, int which) {
  const int m = cost.num_residuals();
  const int size = cost.parameter_block_sizes()[which];
  std::vector<double> r(m);
  RowMajorJ l(m, size);
  std::vector<double*> jacobians(cost.parameter_block_sizes().size(), nullptr);
  jacobians[which] = l.data();
  CHECK(EvaluateCost(cost, blocks, r.data(), jacobians.data()));
  return (l.transpose() * l)
      .ldlt()
      .solve(Eigen::MatrixXd::Identity(size, size));
}

// The parameters the filter carries beside the state: every estimated
// constant bias and scale, and the current value of every random-walk bias.
// Holding them at their prior means instead would make the filter trust a
// biased sensor fully (a gyro's bias turns straight into heading drift).
struct Augmentation {
  struct Slot {
    int offset = 0;  // in the augmented vector, after the state
    int size = 0;
    double* block = nullptr;  // constant: its block; walk: the current one
    int sensor = -1;          // walk: the sensor, else -1
    Eigen::MatrixXd prior_cov;
    Eigen::MatrixXd walk_q;   // walk: Q per second
    double block_time = 0.0;  // walk: the current block's time
    int block_index = 0;      // walk: the current block
  };
  std::vector<Slot> slots;
  int size = 0;  // total parameter dimension
  std::unordered_map<const double*, int> constant_slot;
  std::vector<int> walk_slot;  // by sensor, -1 if none
  // Integrated sensors (two-state factors): a clone of the state at the
  // sensor's previous row (stochastic cloning), so that the interval's two
  // ends keep their correlation. By sensor: the clone's index, or -1.
  std::vector<int> clone;
  int num_clones = 0;
};

// A stand-in for a parameter without a prior: the filter needs a finite
// covariance, and this one says "unknown" on any scale fgs meets. It is
// used only for the initial guess; the smoother itself has no such prior.
constexpr double kFlatVariance = 1e8;

Augmentation Augment(FactorGraph* graph) {
  Augmentation aug;
  aug.walk_slot.assign(graph->sensors.size(), -1);
  aug.clone.assign(graph->sensors.size(), -1);
  ceres::Problem& problem = *graph->problem;
  std::vector<ceres::ResidualBlockId> ids;
  auto prior_of = [&](double* block, int size, double* walk_next,
                      Eigen::MatrixXd* walk_cov) {
    Eigen::MatrixXd cov = kFlatVariance * Eigen::MatrixXd::Identity(size, size);
    problem.GetResidualBlocksForParameterBlock(block, &ids);
    std::vector<double*> params;
    for (ceres::ResidualBlockId id : ids) {
      problem.GetParameterBlocksForResidualBlock(id, &params);
      const ceres::CostFunction& cost =
          *problem.GetCostFunctionForResidualBlock(id);
      if (params.size() == 1) {
        cov = CovarianceOf(cost, params.data(), 0);
      } else if (walk_cov != nullptr && params.size() == 2 &&
                 params[0] == block && params[1] == walk_next) {
        *walk_cov = CovarianceOf(cost, params.data(), 1);
      }
    }
    return cov;
  };
  for (const MeasurementEntry& m : graph->measurements) {
    const SensorBlocks& b = graph->sensors[m.sensor];
    const int first_param = m.prev_state >= 0 ? 2 : 1;
    if (m.prev_state >= 0 && aug.clone[m.sensor] < 0) {
      aug.clone[m.sensor] = aug.num_clones++;
    }
    for (size_t i = first_param; i < m.blocks.size(); ++i) {
      double* block = m.blocks[i];
      if (problem.IsParameterBlockConstant(block)) continue;
      const bool walk = b.bias_model == ParameterModel::kRandomWalk &&
                        static_cast<int>(i) == first_param;
      if (walk ? aug.walk_slot[m.sensor] >= 0
               : aug.constant_slot.count(block) > 0) {
        continue;
      }
      Augmentation::Slot slot;
      slot.offset = aug.size;
      slot.size = problem.ParameterBlockSize(block);
      if (walk) {
        slot.sensor = m.sensor;
        slot.block = graph->sensors[m.sensor].bias(0);
        slot.block_time = b.bias_times[0];
        Eigen::MatrixXd walk_cov;
        double* next = b.num_bias_blocks() > 1
                           ? graph->sensors[m.sensor].bias(1)
                           : nullptr;
        slot.prior_cov = prior_of(slot.block, slot.size, next, &walk_cov);
        slot.walk_q = walk_cov.size() > 0
                          ? Eigen::MatrixXd(walk_cov /
                                            (b.bias_times[1] - b.bias_times[0]))
                          : Eigen::MatrixXd::Zero(slot.size, slot.size);
        aug.walk_slot[m.sensor] = static_cast<int>(aug.slots.size());
      } else {
        slot.block = block;
        slot.prior_cov = prior_of(block, slot.size, nullptr, nullptr);
        aug.constant_slot[block] = static_cast<int>(aug.slots.size());
      }
      aug.size += slot.size;
      aug.slots.push_back(std::move(slot));
    }
  }
  return aug;
}

// The filter on z = [x, parameters, clones] and the smoother on its first
// part [x, parameters], of dimension D (Eigen::Dynamic: any). With neither
// parameters nor clones D is the state dimension, fixed, which keeps the
// per-state work free of heap allocations.
template <int D>
void Initialize(InitialGuess guess, Augmentation* aug, FactorGraph* graph,
                std::vector<GatedMeasurement>* gated) {
  using Vec = Eigen::Matrix<double, D, 1>;
  using Mat = Eigen::Matrix<double, D, D>;
  // The state's own dimension: D when there are no parameters.
  using StateMat = Eigen::Matrix<double, D, D, Eigen::RowMajor>;
  using StateVec = Eigen::Matrix<double, D, 1>;
  const int n = graph->dim;
  const int dp = n + aug->size;            // smoothed: state and parameters
  const int d = dp + n * aug->num_clones;  // filtered: and the clones
  auto clone_at = [&](int sensor) { return dp + n * aug->clone[sensor]; };
  const int num_states = graph->num_states();
  const StateType type = graph->state_type;
  ceres::Problem& problem = *graph->problem;
  auto wrap = [&](auto* z) {
    for (int i = 0; i < n; ++i) {
      if (StateIsAngle(type, i)) (*z)[i] = WrapAngle((*z)[i]);
    }
  };
  // z <-> the blocks it stands for.
  auto load = [&](int k, Vec* z) {
    z->head(n) = Eigen::Map<const Eigen::VectorXd>(graph->state(k), n);
    for (const auto& s : aug->slots) {
      z->segment(n + s.offset, s.size) =
          Eigen::Map<const Eigen::VectorXd>(s.block, s.size);
    }
  };
  auto store = [&](int k, const Vec& z) {
    Eigen::Map<Eigen::VectorXd>(graph->state(k), n) = z.head(n);
    for (const auto& s : aug->slots) {
      Eigen::Map<Eigen::VectorXd>(s.block, s.size) =
          z.segment(n + s.offset, s.size);
    }
  };

  Mat P = Mat::Zero(d, d);
  {
    const double* blocks[] = {graph->state(0)};
    P.topLeftCorner(n, n) = CovarianceOf(
        *problem.GetCostFunctionForResidualBlock(graph->prior), blocks, 0);
  }
  for (const auto& slot : aug->slots) {
    P.block(n + slot.offset, n + slot.offset, slot.size, slot.size) =
        slot.prior_cov;
  }
  for (int c = 0; c < aug->num_clones; ++c) {
    // Every clone starts as a copy of x_0: fully correlated with it.
    P.block(dp + n * c, 0, n, n) = P.topLeftCorner(n, n);
    P.block(0, dp + n * c, n, n) = P.topLeftCorner(n, n);
    for (int c2 = 0; c2 < aug->num_clones; ++c2) {
      P.block(dp + n * c, dp + n * c2, n, n) = P.topLeftCorner(n, n);
    }
  }

  // Per state: filtered mean and covariance; for k > 0 also the state
  // transition from k - 1, the predicted covariance and mean.
  // Stored for the backward pass: the [x, parameters] part only.
  const size_t dd = static_cast<size_t>(dp) * dp,
               nn = static_cast<size_t>(n) * n;
  std::vector<double> filtered_P(dd * num_states), predicted_P(dd * num_states),
      transition(nn * num_states),
      filtered_z(static_cast<size_t>(dp) * num_states),
      predicted_z(static_cast<size_t>(dp) * num_states);
  auto mat_at = [&](std::vector<double>& v, int k) {
    return Eigen::Map<Mat>(&v[dd * k], dp, dp);
  };
  auto vec_at = [&](std::vector<double>& v, int k) {
    return Eigen::Map<Vec>(&v[static_cast<size_t>(dp) * k], dp);
  };

  int max_rows = 0;
  for (size_t e = 0, rows = 0; e < graph->measurements.size(); ++e) {
    const MeasurementEntry& m = graph->measurements[e];
    if (e > 0 && graph->measurements[e - 1].state != m.state) rows = 0;
    rows += m.cost->num_residuals();
    max_rows = std::max(max_rows, static_cast<int>(rows));
  }
  Eigen::VectorXd rr(max_rows), innovation_buffer(max_rows);
  Eigen::Matrix<double, Eigen::Dynamic, D> J(max_rows, d);
  std::vector<RowMajorJ> je;
  // The update's S = J P J^T + I (rows x rows) and K^T = S^-1 J P (rows x d),
  // column-major with leading dimension rows, in buffers made once.
  std::vector<double> s_buffer(static_cast<size_t>(max_rows) * max_rows),
      kt_buffer(static_cast<size_t>(max_rows) * d);
  std::vector<double*> jacobians;
  const Mat identity = Mat::Identity(d, d);

  Vec z(d);
  load(0, &z);
  for (int c = 0; c < aug->num_clones; ++c)
    z.segment(dp + n * c, n) = z.head(n);
  std::vector<const double*> eval_blocks;
  // A row's whitened residual and its Jacobian over z at the current z, into
  // rows [at, at + m) of rr and J; false if the cost cannot be evaluated.
  auto evaluate_row = [&](const MeasurementEntry& m, int at) {
    const int me = m.cost->num_residuals();
    je.resize(m.blocks.size());
    jacobians.assign(m.blocks.size(), nullptr);
    const int wrt = m.prev_state >= 0 ? 1 : 0;
    eval_blocks.assign(m.blocks.begin(), m.blocks.end());
    if (wrt == 1) eval_blocks[0] = z.data() + clone_at(m.sensor);
    for (size_t i = 0; i < m.blocks.size(); ++i) {
      if (i > static_cast<size_t>(wrt) &&
          problem.IsParameterBlockConstant(m.blocks[i])) {
        continue;
      }
      // The states (the first wrt + 1 blocks) are n wide; Problem's lookup
      // of a block's size is a search of its block map.
      je[i].resize(me, i <= static_cast<size_t>(wrt)
                           ? n
                           : problem.ParameterBlockSize(m.blocks[i]));
      jacobians[i] = je[i].data();
    }
    if (!EvaluateCost(*m.cost, eval_blocks.data(), rr.data() + at,
                      jacobians.data())) {
      return false;
    }
    auto rows_of = J.middleRows(at, me);
    rows_of.setZero();
    rows_of.leftCols(n) = je[wrt];
    if (wrt == 1) rows_of.middleCols(clone_at(m.sensor), n) = je[0];
    for (size_t i = wrt + 1; i < m.blocks.size(); ++i) {
      if (jacobians[i] == nullptr) continue;
      const int w = static_cast<int>(i) == wrt + 1 && m.bias_block >= 0
                        ? aug->walk_slot[m.sensor]
                        : -1;
      const int slot = w >= 0 ? w : aug->constant_slot.at(m.blocks[i]);
      const auto& s = aug->slots[slot];
      rows_of.middleCols(n + s.offset, s.size) += je[i];
    }
    return true;
  };
  // Gating: each sensor's threshold (infinite: no gate), found on first use;
  // by row of the current state, whether it was gated.
  std::vector<double> gate_threshold(graph->sensors.size(), -1.0);
  bool any_gate = false;
  for (const SensorBlocks& b : graph->sensors) any_gate |= b.gate > 0.0;
  std::vector<char> row_gated;
  size_t next_measurement = 0;
  for (int k = 0; k < num_states; ++k) {
    Eigen::Map<Eigen::VectorXd> x(graph->state(k), n);
    const size_t first = next_measurement;
    while (next_measurement < graph->measurements.size() &&
           graph->measurements[next_measurement].state == k) {
      ++next_measurement;
    }
    if (k > 0) {
      // Predict the state: solve r(x_{k-1}, x_k) = 0 for x_k by Newton's
      // method, with A = dr/dx_{k-1} and B = dr/dx_k at the solution;
      // F = -B^-1 A, Q = B^-1 B^-T. The parameters do not move.
      const ceres::CostFunction& motion = *graph->motion_costs[k - 1];
      CHECK_EQ(motion.num_residuals(), n);
      x = Eigen::Map<const Eigen::VectorXd>(graph->state(k - 1), n);
      const double* blocks[] = {graph->state(k - 1), graph->state(k)};
      StateVec r(n);
      StateMat a(n, n), b(n, n);
      double* jac[] = {a.data(), b.data()};
      bool ok = EvaluateCost(motion, blocks, r.data(), jac);
      Eigen::FullPivLU<StateMat> lu(b);
      for (int it = 0; ok && it < 4; ++it) {
        const StateVec dx = lu.solve(r);
        if (dx.norm() <= 1e-13 * (1.0 + x.norm())) break;  // A, B are at x
        x -= dx;
        ok = EvaluateCost(motion, blocks, r.data(), jac);
        lu.compute(b);
      }
      const StateMat b_inv = lu.inverse();
      const StateMat F = -b_inv * a;
      P.topLeftCorner(n, n) =
          F * P.topLeftCorner(n, n) * F.transpose() + b_inv * b_inv.transpose();
      if (d > n) {
        P.topRightCorner(n, d - n) = F * P.topRightCorner(n, d - n);
        P.bottomLeftCorner(d - n, n) = P.topRightCorner(n, d - n).transpose();
      }
      Eigen::Map<StateMat>(&transition[nn * k], n, n) = F;
      // Random-walk biases step to the block of this state's rows.
      for (size_t e = first; e < next_measurement; ++e) {
        const MeasurementEntry& m = graph->measurements[e];
        const int w = aug->walk_slot[m.sensor];
        if (w < 0) continue;
        Augmentation::Slot& s = aug->slots[w];
        if (m.bias_block == s.block_index) continue;
        SensorBlocks& b = graph->sensors[m.sensor];
        double* next = b.bias(m.bias_block);
        std::copy(s.block, s.block + s.size, next);
        P.block(n + s.offset, n + s.offset, s.size, s.size) +=
            s.walk_q * (b.bias_times[m.bias_block] - s.block_time);
        s.block = next;
        s.block_time = b.bias_times[m.bias_block];
        s.block_index = m.bias_block;
      }
      load(k, &z);
      mat_at(predicted_P, k) = P.topLeftCorner(dp, dp);
      vec_at(predicted_z, k) = z.head(dp);
    }
    // Update with every row at this state, iterated: at z_i,
    // -r(z_i) - J (z_prior - z_i) = J dz + noise,  dz = z - z_prior.
    // Gate each row of a gated sensor on its own against the prediction
    // (z, P): NIS = r^T (J P J^T + I)^-1 r (solver/gating.h).
    row_gated.assign(next_measurement - first, 0);
    for (size_t e = first; any_gate && e < next_measurement; ++e) {
      const MeasurementEntry& m = graph->measurements[e];
      const double gate = graph->sensors[m.sensor].gate;
      if (!(gate > 0.0)) continue;
      const int me = m.cost->num_residuals();
      double& threshold = gate_threshold[m.sensor];
      if (threshold < 0.0) threshold = GateThreshold(gate, me);
      if (!evaluate_row(m, 0)) continue;  // not judged (not used either)
      const GateTest test = TestGate(rr.head(me), J.topRows(me), P, threshold);
      if (test.passed) continue;
      row_gated[e - first] = 1;
      if (gated != nullptr) {
        gated->push_back({static_cast<int>(e), test.nis, test.threshold});
      }
    }
    if (next_measurement > first) {
      const Vec z_prior = z;
      for (int it = 0; it < 4; ++it) {
        int rows = 0;
        for (size_t e = first; e < next_measurement; ++e) {
          const MeasurementEntry& m = graph->measurements[e];
          if (row_gated[e - first]) continue;
          if (!evaluate_row(m, rows)) continue;
          rows += m.cost->num_residuals();
        }
        if (rows == 0) break;
        const auto Jr = J.topRows(rows);
        Vec dz_i = z - z_prior;
        wrap(&dz_i);
        auto innovation = innovation_buffer.head(rows);
        innovation.noalias() = Jr * dz_i;
        innovation -= rr.head(rows);
        // K = P J^T S^-1, S = J P J^T + I; K^T = S^-1 J P. S >= I: its
        // Cholesky factor exists (unless something is not finite).
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, D>> Kt(
            kt_buffer.data(), rows, d);
        Kt.noalias() = Jr * P;
        Eigen::Map<Eigen::MatrixXd> S(s_buffer.data(), rows, rows);
        S.noalias() = Kt * Jr.transpose();
        S.diagonal().array() += 1.0;
        if (!CholeskyInPlace(rows, S.data())) break;
        CholeskySolveInPlace(rows, S.data(), d, Kt.data());
        const Vec step = Kt.transpose() * innovation;
        Vec updated = z_prior + step;
        if (!updated.allFinite()) break;
        wrap(&updated);
        z = updated;
        store(k, z);
        if (it == 3 || (step - dz_i).norm() < 1e-10 * (1.0 + z.norm())) {
          const Mat IKJ = identity - Kt.transpose() * Jr;
          P = IKJ * P * IKJ.transpose() + Kt.transpose() * Kt;
          break;
        }
      }
    }
    // Each integrated sensor with a row here starts its next interval at
    // this state: its clone becomes a copy of x_k.
    for (size_t e = first; e < next_measurement; ++e) {
      const MeasurementEntry& m = graph->measurements[e];
      if (m.prev_state < 0) continue;
      const int c = clone_at(m.sensor);
      z.segment(c, n) = z.head(n);
      P.middleRows(c, n) = P.topRows(n);
      P.middleCols(c, n) = P.leftCols(n);
    }
    mat_at(filtered_P, k) = P.topLeftCorner(dp, dp);
    vec_at(filtered_z, k) = z.head(dp);
  }
  if (guess != InitialGuess::kSmoother) return;

  // RTS backward pass over the means, on z (the parameters are constant in
  // the transition, F_z = diag(F, I)):
  //   z_k += P_k F_z^T (P-_{k+1})^-1 (zs_{k+1} - z-_{k+1}).
  // Each random-walk block takes the smoothed value at its state, the
  // constant parameters the value at the first state (all the data).
  std::vector<int> walk_next(aug->slots.size(), 0);
  for (size_t w = 0; w < aug->slots.size(); ++w) {
    if (aug->slots[w].sensor >= 0) {
      walk_next[w] = graph->sensors[aug->slots[w].sensor].num_bias_blocks() - 1;
    }
  }
  auto store_walks = [&](int k, const Vec& zs) {
    for (size_t w = 0; w < aug->slots.size(); ++w) {
      const auto& slot = aug->slots[w];
      if (slot.sensor < 0) continue;
      SensorBlocks& b = graph->sensors[slot.sensor];
      for (int& j = walk_next[w]; j >= 0 && b.bias_state[j] >= k; --j) {
        Eigen::Map<Eigen::VectorXd>(b.bias(j), slot.size) =
            zs.segment(n + slot.offset, slot.size);
      }
    }
  };
  Vec zs = vec_at(filtered_z, num_states - 1);
  store_walks(num_states - 1, zs);
  Eigen::LDLT<Mat> p_ldlt(dp);
  Mat Fz = Mat::Identity(dp, dp);
  for (int k = num_states - 2; k >= 0; --k) {
    Vec diff = zs - vec_at(predicted_z, k + 1);
    wrap(&diff);
    p_ldlt.compute(mat_at(predicted_P, k + 1));
    Fz.topLeftCorner(n, n) =
        Eigen::Map<const StateMat>(&transition[nn * (k + 1)], n, n);
    Vec smoothed =
        vec_at(filtered_z, k) +
        mat_at(filtered_P, k) * (Fz.transpose() * p_ldlt.solve(diff));
    if (!smoothed.allFinite()) smoothed = vec_at(filtered_z, k);
    wrap(&smoothed);
    Eigen::Map<Eigen::VectorXd>(graph->state(k), n) = smoothed.head(n);
    store_walks(k, smoothed);
    zs = smoothed;
  }
  for (const auto& slot : aug->slots) {
    if (slot.sensor >= 0) continue;
    Eigen::Map<Eigen::VectorXd>(slot.block, slot.size) =
        zs.segment(n + slot.offset, slot.size);
  }
}

}  // namespace

void InitializeStates(InitialGuess guess, FactorGraph* graph,
                      std::vector<GatedMeasurement>* gated) {
  const int n = graph->dim;
  const int num_states = graph->num_states();
  if (gated != nullptr) gated->clear();
  if (guess == InitialGuess::kPrior && gated != nullptr &&
      std::any_of(graph->sensors.begin(), graph->sensors.end(),
                  [](const SensorBlocks& b) { return b.gate > 0.0; })) {
    // The gate needs the filter's predictions: run the forward pass for its
    // verdicts, then put every state, bias and scale back where it was.
    const std::vector<double> states = graph->states;
    std::vector<std::vector<double>> parameters;
    auto each_block = [&](auto&& f) {
      for (SensorBlocks& b : graph->sensors) {
        for (int j = 0; j < b.num_bias_blocks(); ++j) f(b.bias(j), b.bias_dim);
        if (b.has_scale) f(b.scale_block(), 1);
      }
    };
    each_block(
        [&](double* p, int size) { parameters.emplace_back(p, p + size); });
    InitializeStates(InitialGuess::kFilter, graph, gated);
    std::copy(states.begin(), states.end(), graph->states.begin());
    size_t i = 0;
    each_block([&](double* p, int size) {
      std::copy(parameters[i].begin(), parameters[i].end(), p);
      ++i;
    });
  }
  if (guess == InitialGuess::kPrior) {
    const Eigen::VectorXd prior_mean =
        Eigen::Map<const Eigen::VectorXd>(graph->state(0), n);
    for (int k = 1; k < num_states; ++k) {
      Eigen::Map<Eigen::VectorXd>(graph->state(k), n) = prior_mean;
    }
    return;
  }
  Augmentation aug = Augment(graph);
  const bool plain = aug.size == 0 && aug.num_clones == 0;
  if (plain && n == 4) {
    Initialize<4>(guess, &aug, graph, gated);
  } else if (plain && n == 5) {
    Initialize<5>(guess, &aug, graph, gated);
  } else {
    Initialize<Eigen::Dynamic>(guess, &aug, graph, gated);
  }
}

}  // namespace fgs
