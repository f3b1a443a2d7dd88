#include "solver/initializer.h"

#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "factors/angles.h"
#include "glog/logging.h"

namespace fgs {
namespace {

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

// The filter and smoother for states of dimension N (Eigen::Dynamic: any),
// n = the state dimension. Fixed sizes keep the per-state work free of heap
// allocations; the buffers of the stacked measurements are reused.
template <int N>
void Initialize(InitialGuess guess, FactorGraph* graph) {
  using Vec = Eigen::Matrix<double, N, 1>;
  using Mat = Eigen::Matrix<double, N, N>;
  using RowMat =
      Eigen::Matrix<double, N, N, N == 1 ? Eigen::ColMajor : Eigen::RowMajor>;
  const int n = graph->dim;
  const int num_states = graph->num_states();
  const StateType type = graph->state_type;
  auto wrap = [&](auto* x) {
    for (int i = 0; i < n; ++i) {
      if (StateIsAngle(type, i)) (*x)[i] = WrapAngle((*x)[i]);
    }
  };

  // The prior's covariance, from its whitening: P = (L^T L)^-1.
  const auto* prior =
      graph->problem->GetCostFunctionForResidualBlock(graph->prior);
  CHECK_EQ(prior->num_residuals(), n);
  Vec r0(n);
  RowMat l(n, n);
  {
    const double* blocks[] = {graph->state(0)};
    double* jacobians[] = {l.data()};
    CHECK(EvaluateCost(*prior, blocks, r0.data(), jacobians));
  }
  const Mat identity = Mat::Identity(n, n);
  Mat P = (l.transpose() * l).ldlt().solve(identity);

  // Per state: the filtered covariance, and (for k > 0) the transition from
  // k - 1, the predicted covariance and the predicted mean.
  const size_t nn = static_cast<size_t>(n) * n;
  std::vector<double> filtered_P(nn * num_states), predicted_P(nn * num_states),
      transition(nn * num_states),
      predicted_x(static_cast<size_t>(n) * num_states);
  auto mat_at = [&](std::vector<double>& v, int k) {
    return Eigen::Map<Mat>(&v[nn * k], n, n);
  };

  // The largest number of whitened rows at one state, for the buffers.
  int max_rows = 0;
  for (size_t e = 0, rows = 0; e < graph->measurements.size(); ++e) {
    const MeasurementEntry& m = graph->measurements[e];
    if (e > 0 && graph->measurements[e - 1].state != m.state) rows = 0;
    rows += m.cost->num_residuals();
    max_rows = std::max(max_rows, static_cast<int>(rows));
  }
  using RowMajorJ =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::VectorXd rr(max_rows);
  Eigen::Matrix<double, Eigen::Dynamic, N> J(max_rows, n);
  std::vector<double> je(static_cast<size_t>(max_rows) *
                         n);  // one cost's Jacobian
  Eigen::MatrixXd S, Kt;
  Eigen::LDLT<Eigen::MatrixXd> s_ldlt;
  std::vector<double*> jacobians;

  size_t next_measurement = 0;
  for (int k = 0; k < num_states; ++k) {
    Eigen::Map<Vec> x(graph->state(k), n);
    if (k > 0) {
      // Predict: solve r(x_{k-1}, x_k) = 0 for x_k by Newton's method, with
      // A = dr/dx_{k-1} and B = dr/dx_k at the solution.
      const ceres::CostFunction& motion = *graph->motion_costs[k - 1];
      CHECK_EQ(motion.num_residuals(), n);
      x = Eigen::Map<const Vec>(graph->state(k - 1), n);
      const double* blocks[] = {graph->state(k - 1), graph->state(k)};
      Vec r(n);
      RowMat a(n, n), b(n, n);
      double* jac[] = {a.data(), b.data()};
      bool ok = EvaluateCost(motion, blocks, r.data(), jac);
      Eigen::FullPivLU<Mat> lu(n, n);
      lu.compute(b);
      for (int it = 0; ok && it < 4; ++it) {
        const Vec dx = lu.solve(r);
        if (dx.norm() <= 1e-13 * (1.0 + x.norm())) break;  // A, B are at x
        x -= dx;
        ok = EvaluateCost(motion, blocks, r.data(), jac);
        lu.compute(b);
      }
      const Mat b_inv = lu.inverse();
      const Mat F = -b_inv * a;
      P = F * P * F.transpose() + b_inv * b_inv.transpose();
      mat_at(transition, k) = F;
      mat_at(predicted_P, k) = P;
      Eigen::Map<Vec>(&predicted_x[static_cast<size_t>(n) * k], n) = x;
    }
    // Update with every row at this state, iterated.
    const size_t first = next_measurement;
    while (next_measurement < graph->measurements.size() &&
           graph->measurements[next_measurement].state == k) {
      ++next_measurement;
    }
    if (next_measurement > first) {
      const Vec x_prior = x;
      for (int it = 0; it < 4; ++it) {
        int rows = 0;
        for (size_t e = first; e < next_measurement; ++e) {
          const MeasurementEntry& m = graph->measurements[e];
          const int wrt = m.prev_state >= 0 ? 1 : 0;
          const int me = m.cost->num_residuals();
          jacobians.assign(m.blocks.size(), nullptr);
          jacobians[wrt] = je.data();
          if (!EvaluateCost(*m.cost, m.blocks.data(), rr.data() + rows,
                            jacobians.data())) {
            continue;
          }
          J.middleRows(rows, me) =
              Eigen::Map<const RowMajorJ>(je.data(), me, n);
          rows += me;
        }
        if (rows == 0) break;
        const auto Jr = J.topRows(rows);
        // -r(x_i) - J (x_prior - x_i) = J dx + noise, dx = x - x_prior.
        Vec dx_i = x - x_prior;
        wrap(&dx_i);
        const Eigen::VectorXd innovation = -rr.head(rows) + Jr * dx_i;
        // K = P J^T S^-1, S = J P J^T + I; K^T = S^-1 J P.
        const Eigen::Matrix<double, Eigen::Dynamic, N> JP = Jr * P;
        S.noalias() = JP * Jr.transpose();
        S.diagonal().array() += 1.0;
        s_ldlt.compute(S);
        Kt = s_ldlt.solve(JP);
        const Vec step = Kt.transpose() * innovation;
        Vec updated = x_prior + step;
        if (!updated.allFinite()) break;
        wrap(&updated);
        x = updated;
        if (it == 3 || (step - dx_i).norm() < 1e-10 * (1.0 + x.norm())) {
          const Mat IKJ = identity - Kt.transpose() * Jr;
          P = IKJ * P * IKJ.transpose() + Kt.transpose() * Kt;
          break;
        }
      }
    }
    mat_at(filtered_P, k) = P;
  }
  if (guess != InitialGuess::kSmoother) return;
  // RTS backward pass over the means: x_k += P_k F^T (P-_{k+1})^-1 (xs_{k+1} -
  // x-_{k+1}).
  Vec next_smoothed = Eigen::Map<const Vec>(graph->state(num_states - 1), n);
  Eigen::LDLT<Mat> p_ldlt(n);
  for (int k = num_states - 2; k >= 0; --k) {
    Eigen::Map<Vec> x(graph->state(k), n);
    Vec diff =
        next_smoothed - Eigen::Map<const Vec>(
                            &predicted_x[static_cast<size_t>(n) * (k + 1)], n);
    wrap(&diff);
    p_ldlt.compute(mat_at(predicted_P, k + 1));
    const Vec y = p_ldlt.solve(diff);
    Vec smoothed =
        x + mat_at(filtered_P, k) * (mat_at(transition, k + 1).transpose() * y);
    if (smoothed.allFinite()) {
      wrap(&smoothed);
      x = smoothed;
    }
    next_smoothed = x;
  }
}

}  // namespace

void InitializeStates(InitialGuess guess, FactorGraph* graph) {
  const int n = graph->dim;
  const int num_states = graph->num_states();
  if (guess == InitialGuess::kPrior) {
    const Eigen::VectorXd prior_mean =
        Eigen::Map<const Eigen::VectorXd>(graph->state(0), n);
    for (int k = 1; k < num_states; ++k) {
      Eigen::Map<Eigen::VectorXd>(graph->state(k), n) = prior_mean;
    }
    return;
  }
  switch (n) {
    case 4:
      Initialize<4>(guess, graph);
      break;
    case 5:
      Initialize<5>(guess, graph);
      break;
    default:
      Initialize<Eigen::Dynamic>(guess, graph);
      break;
  }
}

}  // namespace fgs
