#include "factors/whitening.h"

#include <cmath>

#include "Eigen/Cholesky"

namespace fgs {

bool IsSymmetricPositiveDefinite(const Eigen::MatrixXd& m) {
  if (m.rows() == 0 || m.rows() != m.cols() || !m.allFinite()) return false;
  const double scale = m.cwiseAbs().maxCoeff();
  if ((m - m.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) return false;
  Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (m + m.transpose()));
  if (llt.info() != Eigen::Success) return false;
  // Reject matrices that are positive definite only by rounding.
  const Eigen::VectorXd d = llt.matrixL().toDenseMatrix().diagonal();
  return d.minCoeff() > 1e-12 * std::sqrt(scale);
}

bool SqrtInformation(const Eigen::MatrixXd& cov, Eigen::MatrixXd* sqrt_info) {
  if (!IsSymmetricPositiveDefinite(cov)) return false;
  // L is the upper Cholesky factor of cov^-1:  cov^-1 = L^T L.
  const Eigen::MatrixXd info =
      cov.selfadjointView<Eigen::Lower>().llt().solve(
          Eigen::MatrixXd::Identity(cov.rows(), cov.cols()));
  Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (info + info.transpose()));
  if (llt.info() != Eigen::Success) return false;
  *sqrt_info = llt.matrixU();
  return true;
}

}  // namespace fgs
