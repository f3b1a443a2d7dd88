// Square-root information matrices: the whitening of every factor.

#ifndef FGS_FACTORS_WHITENING_H_
#define FGS_FACTORS_WHITENING_H_

#include "Eigen/Core"

namespace fgs {

// Returns the upper-triangular L with L^T L = cov^-1, or false if cov is not
// symmetric positive definite.
bool SqrtInformation(const Eigen::MatrixXd& cov, Eigen::MatrixXd* sqrt_info);

// True if m is square, symmetric (to a relative 1e-9) and positive definite.
bool IsSymmetricPositiveDefinite(const Eigen::MatrixXd& m);

}  // namespace fgs

#endif  // FGS_FACTORS_WHITENING_H_
