#include "solver/core/gate.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "factors/motion_prediction.h"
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

GateTest TestGateAfterMotion(ceres::CostFunction* motion,
                             const MotionModelInfo& model, double dt,
                             const double* x_a, const ceres::CostFunction& row,
                             const std::vector<const double*>& blocks,
                             int predicted, const std::vector<bool>& is_free,
                             const Eigen::Ref<const Eigen::MatrixXd>& P,
                             double threshold) {
  using RowMajor =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int n = model.dim;
  GateTest failed;
  failed.nis = kInfinity;
  failed.threshold = threshold;
  failed.passed = false;
  MotionPrediction prediction;
  if (motion != nullptr) {
    if (!PredictMotion(motion, model, x_a, dt, &prediction)) return failed;
  } else {
    prediction.x = Eigen::Map<const Eigen::VectorXd>(x_a, n);
    prediction.F = Eigen::MatrixXd::Identity(n, n);
    prediction.Q = Eigen::MatrixXd::Zero(n, n);
  }
  // The row's residual and Jacobians at [given blocks, x_t].
  const std::vector<int32_t>& sizes = row.parameter_block_sizes();
  const int m = row.num_residuals();
  std::vector<const double*> at = blocks;
  at[predicted] = prediction.x.data();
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
  Jz.leftCols(n) = Jt * prediction.F;
  for (size_t i = 0, col = n; i < blocks.size(); ++i) {
    if (static_cast<int>(i) == predicted || !is_free[i]) continue;
    Jz.middleCols(col, sizes[i]) = jac[i];
    col += sizes[i];
  }
  if (!Jz.allFinite()) return failed;
  Eigen::MatrixXd S =
      Jz * P * Jz.transpose() + Jt * prediction.Q * Jt.transpose();
  S.diagonal().array() += 1.0;
  return Finish(r, S, threshold);
}

void GatedRows::Add(const GatedRow& row) {
  if (row.sensor >= static_cast<int>(count_.size())) {
    count_.resize(row.sensor + 1, 0);
  }
  if (keep_ < 0 || count_[row.sensor] < keep_) rows_.push_back(row);
  ++count_[row.sensor];
}

int64_t GatedRows::total() const {
  int64_t t = 0;
  for (int64_t c : count_) t += c;
  return t;
}

void GatedRows::SortByRow() {
  std::stable_sort(
      rows_.begin(), rows_.end(), [](const GatedRow& a, const GatedRow& b) {
        return a.source != b.source ? a.source < b.source : a.row < b.row;
      });
}

std::vector<std::string> GatedRows::Describe(
    const std::vector<std::string>& sensor_names,
    const std::vector<std::string>& sources) const {
  std::vector<std::string> lines;
  for (size_t s = 0; s < count_.size(); ++s) {
    if (count_[s] == 0) continue;
    std::string text =
        "gated " + std::to_string(count_[s]) + " rows of sensor " +
        (s < sensor_names.size() ? sensor_names[s] : std::to_string(s)) +
        " (lines";
    int listed = 0;
    for (const GatedRow& g : rows_) {
      if (g.sensor != static_cast<int>(s)) continue;
      if (listed == 10) break;
      text += listed++ > 0 ? ", " : " ";
      if (sources.size() > 1 && g.source < static_cast<int>(sources.size())) {
        text += sources[g.source] + ":";
      }
      text += std::to_string(g.line);
    }
    if (listed < count_[s]) text += " ...";
    lines.push_back(text + ")");
  }
  return lines;
}

}  // namespace fgs
