#include "solver/gating.h"

#include <cmath>
#include <limits>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "problems/metrics.h"

namespace fgs {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// NIS = r^T S^-1 r for S symmetric positive definite (S >= I here).
GateTest Finish(const Eigen::Ref<const Eigen::VectorXd>& r,
                const Eigen::MatrixXd& S, double threshold) {
  GateTest test;
  test.threshold = threshold;
  test.nis = kInfinity;
  if (r.allFinite() && S.allFinite()) {
    const Eigen::LLT<Eigen::MatrixXd> llt(S);
    if (llt.info() == Eigen::Success) {
      test.nis = llt.matrixL().solve(r).squaredNorm();
    }
  }
  // A NaN NIS fails: a row that cannot be evaluated is not plausible.
  test.passed = test.nis <= threshold;
  return test;
}

}  // namespace

double GateThreshold(double probability, int dof) {
  if (!(probability > 0.0) || dof <= 0) return kInfinity;
  return ChiSquareQuantile(probability, dof);
}

GateTest TestGate(const Eigen::Ref<const Eigen::VectorXd>& r,
                  const Eigen::Ref<const Eigen::MatrixXd>& J,
                  const Eigen::Ref<const Eigen::MatrixXd>& P,
                  double threshold) {
  Eigen::MatrixXd S = J * P * J.transpose();
  S.diagonal().array() += 1.0;
  return Finish(r, S, threshold);
}

GateTest TestGateSqrtInformation(const Eigen::Ref<const Eigen::VectorXd>& r,
                                 const Eigen::Ref<const Eigen::MatrixXd>& J,
                                 const Eigen::Ref<const Eigen::MatrixXd>& U,
                                 double threshold) {
  // W = U^-T J^T: solve U^T W = J^T.
  const Eigen::MatrixXd W =
      U.triangularView<Eigen::Upper>().transpose().solve(J.transpose());
  Eigen::MatrixXd S = W.transpose() * W;
  S.diagonal().array() += 1.0;
  return Finish(r, S, threshold);
}

GateTest TestGateAfterMotion(const ceres::CostFunction* motion,
                             const double* x_a, int n,
                             const ceres::CostFunction& row,
                             const std::vector<const double*>& blocks,
                             int predicted, const std::vector<bool>& is_free,
                             const Eigen::Ref<const Eigen::MatrixXd>& P,
                             double threshold,
                             std::vector<double>* x_predicted) {
  using RowMajor =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  GateTest failed;
  failed.nis = kInfinity;
  failed.threshold = threshold;
  failed.passed = false;
  // The prediction x_t, F and Q.
  Eigen::VectorXd xa = Eigen::Map<const Eigen::VectorXd>(x_a, n);
  Eigen::VectorXd xt = xa;
  Eigen::MatrixXd F = Eigen::MatrixXd::Identity(n, n);
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(n, n);
  if (motion != nullptr) {
    Eigen::VectorXd r(n);
    RowMajor a(n, n), b(n, n);
    auto evaluate = [&]() {
      const double* p[] = {xa.data(), xt.data()};
      double* j[] = {a.data(), b.data()};
      return motion->Evaluate(p, r.data(), j) && r.allFinite() &&
             a.allFinite() && b.allFinite();
    };
    bool ok = evaluate();
    for (int it = 0; ok && it < 6; ++it) {
      const Eigen::VectorXd step = b.fullPivLu().solve(r);
      if (!step.allFinite()) {
        ok = false;
        break;
      }
      xt -= step;
      ok = evaluate();  // A, B at the new point
      if (step.norm() <= 1e-12 * (1.0 + xt.norm())) break;
    }
    if (!ok) return failed;
    const Eigen::MatrixXd b_inv = b.fullPivLu().inverse();
    F = -b_inv * a;
    Q = b_inv * b_inv.transpose();
  }
  if (x_predicted != nullptr) x_predicted->assign(xt.data(), xt.data() + n);
  // The row's residual and Jacobians at [given blocks, x_t].
  const std::vector<int32_t>& sizes = row.parameter_block_sizes();
  const int m = row.num_residuals();
  std::vector<const double*> at = blocks;
  at[predicted] = xt.data();
  std::vector<RowMajor> jac(blocks.size());
  std::vector<double*> jac_ptr(blocks.size(), nullptr);
  int dz = n;
  for (size_t i = 0; i < blocks.size(); ++i) {
    if (static_cast<int>(i) != predicted && !is_free[i]) continue;
    jac[i].resize(m, sizes[i]);
    jac_ptr[i] = jac[i].data();
    if (static_cast<int>(i) != predicted) dz += sizes[i];
  }
  if (P.rows() != dz || P.cols() != dz) return failed;
  Eigen::VectorXd r(m);
  if (!row.Evaluate(at.data(), r.data(), jac_ptr.data()) || !r.allFinite()) {
    return failed;
  }
  Eigen::MatrixXd Jz(m, dz);
  const Eigen::MatrixXd Jt = jac[predicted];
  Jz.leftCols(n) = Jt * F;
  for (size_t i = 0, col = n; i < blocks.size(); ++i) {
    if (static_cast<int>(i) == predicted || !is_free[i]) continue;
    Jz.middleCols(col, sizes[i]) = jac[i];
    col += sizes[i];
  }
  if (!Jz.allFinite()) return failed;
  Eigen::MatrixXd S = Jz * P * Jz.transpose() + Jt * Q * Jt.transpose();
  S.diagonal().array() += 1.0;
  return Finish(r, S, threshold);
}

void RemoveGatedMeasurements(const std::vector<GatedMeasurement>& gated,
                             FactorGraph* graph) {
  if (gated.empty()) return;
  std::vector<bool> remove(graph->measurements.size(), false);
  for (const GatedMeasurement& g : gated) {
    if (remove[g.measurement]) continue;
    remove[g.measurement] = true;
    graph->problem->RemoveResidualBlock(graph->measurements[g.measurement].id);
  }
  size_t kept = 0;
  for (size_t i = 0; i < graph->measurements.size(); ++i) {
    if (remove[i]) continue;
    if (kept != i)
      graph->measurements[kept] = std::move(graph->measurements[i]);
    ++kept;
  }
  graph->measurements.resize(kept);
}

}  // namespace fgs
