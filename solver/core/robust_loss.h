// The robust-loss correction of a residual block, as Ceres applies it
// (Triggs et al., Ceres's internal/ceres/corrector.cc): with s = |r|^2 and
// rho', rho'' the loss's derivatives,
//
//   r~ = sqrt(rho') / (1 - a) r,    J~ = sqrt(rho') (I - a r r^T / s) J,
//   a = 1 - sqrt(1 + 2 s rho'' / rho')   (a = 0 when s = 0 or rho'' <= 0),
//
// so that the Gauss-Newton model |r~ + J~ dx|^2 / 2 has the robust cost's
// gradient and, to first order, its Hessian. The cost is rho(s) / 2. Every
// solver (batch, calibrator, window) linearises through this one function.

#ifndef FGS_SOLVER_CORE_ROBUST_LOSS_H_
#define FGS_SOLVER_CORE_ROBUST_LOSS_H_

#include "ceres/loss_function.h"

namespace fgs {

// Corrects m residuals r and the Jacobians jacobians[k] (row-major, m x
// cols[k]; null entries skipped) in place; returns the cost rho(s) / 2.
double ApplyRobustLoss(const ceres::LossFunction& loss, int m, double* r,
                       double* const* jacobians, const int* cols,
                       int num_jacobians);

// The robust cost rho(|r|^2) / 2 of m residuals (|r|^2 / 2 without a loss).
double RobustCost(const ceres::LossFunction* loss, int m, const double* r);

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_ROBUST_LOSS_H_
