#include "solver/initializer.h"

#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "factors/angles.h"
#include "glog/logging.h"

namespace fgs {
namespace {

using RowMajorMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Evaluates a cost with its Jacobian with respect to one block, the others
// held at the values their pointers hold.
bool EvaluateWrt(const ceres::CostFunction& cost,
                 const std::vector<const double*>& blocks, int wrt,
                 Eigen::VectorXd* r, RowMajorMatrix* jac) {
  const int m = cost.num_residuals();
  r->resize(m);
  jac->resize(m, cost.parameter_block_sizes()[wrt]);
  std::vector<double*> jacobians(blocks.size(), nullptr);
  jacobians[wrt] = jac->data();
  return cost.Evaluate(const_cast<double* const*>(
                           reinterpret_cast<const double* const*>(blocks.data())),
                       r->data(), jacobians.data()) &&
         r->allFinite() && jac->allFinite();
}

void WrapAngles(StateType type, Eigen::VectorXd* x) {
  for (int i = 0; i < x->size(); ++i) {
    if (StateIsAngle(type, i)) (*x)[i] = WrapAngle((*x)[i]);
  }
}

}  // namespace

void InitializeStates(InitialGuess guess, FactorGraph* graph) {
  const int n = graph->dim;
  const int num_states = graph->num_states();
  const Eigen::Map<const Eigen::VectorXd> prior_mean(graph->state(0), n);
  if (guess == InitialGuess::kPrior) {
    for (int k = 1; k < num_states; ++k) {
      Eigen::Map<Eigen::VectorXd>(graph->state(k), n) = prior_mean;
    }
    return;
  }
  // The prior's covariance, from its whitening: P = (L^T L)^-1.
  const auto* prior =
      graph->problem->GetCostFunctionForResidualBlock(graph->prior);
  Eigen::VectorXd r;
  RowMajorMatrix jac;
  std::vector<const double*> blocks = {graph->state(0)};
  CHECK(EvaluateWrt(*prior, blocks, 0, &r, &jac));
  Eigen::MatrixXd P = (jac.transpose() * jac).inverse();

  std::vector<Eigen::MatrixXd> filtered_P(num_states), predicted_P(num_states),
      transition(num_states);
  std::vector<Eigen::VectorXd> predicted_x(num_states);
  const Eigen::MatrixXd identity = Eigen::MatrixXd::Identity(n, n);
  size_t next_measurement = 0;
  for (int k = 0; k < num_states; ++k) {
    Eigen::Map<Eigen::VectorXd> x(graph->state(k), n);
    if (k > 0) {
      // Predict: solve r(x_{k-1}, x_k) = 0 for x_k by Newton's method.
      const ceres::CostFunction& motion = *graph->motion_costs[k - 1];
      x = Eigen::Map<const Eigen::VectorXd>(graph->state(k - 1), n);
      blocks = {graph->state(k - 1), graph->state(k)};
      RowMajorMatrix a, b;
      for (int it = 0; it < 4; ++it) {
        if (!EvaluateWrt(motion, blocks, 1, &r, &b)) break;
        x -= b.fullPivLu().solve(r);
      }
      EvaluateWrt(motion, blocks, 0, &r, &a);
      EvaluateWrt(motion, blocks, 1, &r, &b);
      const Eigen::MatrixXd b_inv = b.fullPivLu().inverse();
      const Eigen::MatrixXd F = -b_inv * a;
      P = F * P * F.transpose() + b_inv * b_inv.transpose();
      transition[k] = F;
      predicted_P[k] = P;
      predicted_x[k] = x;
    }
    // Update with every row at this state, iterated.
    const size_t first = next_measurement;
    while (next_measurement < graph->measurements.size() &&
           graph->measurements[next_measurement].state == k) {
      ++next_measurement;
    }
    if (next_measurement > first) {
      const Eigen::VectorXd x_prior = x;
      for (int it = 0; it < 4; ++it) {
        std::vector<Eigen::VectorXd> rs;
        std::vector<RowMajorMatrix> js;
        int rows = 0;
        for (size_t e = first; e < next_measurement; ++e) {
          const MeasurementEntry& m = graph->measurements[e];
          std::vector<const double*> mb(m.blocks.begin(), m.blocks.end());
          const int wrt = m.prev_state >= 0 ? 1 : 0;
          Eigen::VectorXd re;
          RowMajorMatrix je;
          if (!EvaluateWrt(*m.cost, mb, wrt, &re, &je)) continue;
          rows += static_cast<int>(re.size());
          rs.push_back(re);
          js.push_back(je);
        }
        if (rows == 0) break;
        Eigen::VectorXd rr(rows);
        Eigen::MatrixXd J(rows, n);
        int row = 0;
        for (size_t i = 0; i < rs.size(); ++i) {
          rr.segment(row, rs[i].size()) = rs[i];
          J.middleRows(row, rs[i].size()) = js[i];
          row += static_cast<int>(rs[i].size());
        }
        // -r(x_i) - J (x_prior - x_i) = J dx + noise, dx = x - x_prior.
        Eigen::VectorXd dx_i = x - x_prior;
        for (int c = 0; c < n; ++c) {
          if (StateIsAngle(graph->state_type, c)) dx_i[c] = WrapAngle(dx_i[c]);
        }
        const Eigen::VectorXd innovation = -rr + J * dx_i;
        const Eigen::MatrixXd S =
            J * P * J.transpose() + Eigen::MatrixXd::Identity(rows, rows);
        const Eigen::MatrixXd K = P * J.transpose() * S.ldlt().solve(
                                      Eigen::MatrixXd::Identity(rows, rows));
        Eigen::VectorXd updated = x_prior + K * innovation;
        if (!updated.allFinite()) break;
        WrapAngles(graph->state_type, &updated);
        x = updated;
        if (it == 3 || (K * innovation - dx_i).norm() < 1e-10 * (1.0 + x.norm())) {
          const Eigen::MatrixXd IKJ = identity - K * J;
          P = IKJ * P * IKJ.transpose() + K * K.transpose();
          break;
        }
      }
    }
    filtered_P[k] = P;
  }
  if (guess != InitialGuess::kSmoother) return;
  // RTS backward pass over the means.
  Eigen::VectorXd next_smoothed = Eigen::Map<Eigen::VectorXd>(graph->state(num_states - 1), n);
  for (int k = num_states - 2; k >= 0; --k) {
    Eigen::Map<Eigen::VectorXd> x(graph->state(k), n);
    const Eigen::MatrixXd G =
        filtered_P[k] * transition[k + 1].transpose() *
        predicted_P[k + 1].ldlt().solve(identity);
    Eigen::VectorXd diff = next_smoothed - predicted_x[k + 1];
    for (int c = 0; c < n; ++c) {
      if (StateIsAngle(graph->state_type, c)) diff[c] = WrapAngle(diff[c]);
    }
    Eigen::VectorXd smoothed = x + G * diff;
    if (smoothed.allFinite()) {
      WrapAngles(graph->state_type, &smoothed);
      x = smoothed;
    }
    next_smoothed = x;
  }
}

}  // namespace fgs
