#include "factors/whitening.h"

#include <cmath>

#include "Eigen/Cholesky"

namespace fgs {

bool IsSymmetricPositiveDefinite(const Eigen::MatrixXd& m) {
  if (m.rows() == 0 || m.rows() != m.cols() || !m.allFinite()) return false;
  const double scale = m.cwiseAbs().maxCoeff();
  if ((m - m.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) return false;
  if (!(m.diagonal().minCoeff() > 0.0)) return false;
  // Judge definiteness on the correlation matrix D^-1/2 m D^-1/2, so that
  // units (a std of 1e-10 beside one of 100) do not matter. Its Cholesky
  // pivots are sqrt(1 - rho^2), rho the multiple correlation of a component
  // with the earlier ones; a pivot below 1e-6 (|rho| > 1 - 5e-13) is a
  // matrix positive definite only by rounding.
  const Eigen::VectorXd s = m.diagonal().cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd c =
      s.asDiagonal() * (0.5 * (m + m.transpose())) * s.asDiagonal();
  Eigen::LLT<Eigen::MatrixXd> llt(c);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::VectorXd d = llt.matrixL().toDenseMatrix().diagonal();
  return d.minCoeff() > 1e-6;
}

bool SqrtInformation(const Eigen::MatrixXd& cov, Eigen::MatrixXd* sqrt_info) {
  if (!IsSymmetricPositiveDefinite(cov)) return false;
  // L is the upper Cholesky factor of cov^-1:  cov^-1 = L^T L.
  const Eigen::MatrixXd info = cov.selfadjointView<Eigen::Lower>().llt().solve(
      Eigen::MatrixXd::Identity(cov.rows(), cov.cols()));
  Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (info + info.transpose()));
  if (llt.info() != Eigen::Success) return false;
  *sqrt_info = llt.matrixU();
  return true;
}

}  // namespace fgs
