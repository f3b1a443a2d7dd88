#include "solver/core/robust_loss.h"

#include <cmath>

namespace fgs {

double ApplyRobustLoss(const ceres::LossFunction& loss, int m, double* r,
                       double* const* jacobians, const int* cols,
                       int num_jacobians) {
  double s = 0.0;
  for (int i = 0; i < m; ++i) s += r[i] * r[i];
  double rho[3];
  loss.Evaluate(s, rho);
  const double sqrt_rho1 = std::sqrt(rho[1]);
  double residual_scaling = sqrt_rho1;
  double alpha_sq_norm = 0.0;
  if (s > 0.0 && rho[2] > 0.0) {
    const double alpha = 1.0 - std::sqrt(1.0 + 2.0 * s * rho[2] / rho[1]);
    residual_scaling = sqrt_rho1 / (1.0 - alpha);
    alpha_sq_norm = alpha / s;
  }
  for (int k = 0; k < num_jacobians; ++k) {
    double* j = jacobians[k];
    if (j == nullptr) continue;
    const int c_count = cols[k];
    for (int c = 0; c < c_count; ++c) {
      double rj = 0.0;
      if (alpha_sq_norm != 0.0) {
        for (int i = 0; i < m; ++i) rj += r[i] * j[i * c_count + c];
      }
      for (int i = 0; i < m; ++i) {
        j[i * c_count + c] =
            sqrt_rho1 * (j[i * c_count + c] - alpha_sq_norm * r[i] * rj);
      }
    }
  }
  for (int i = 0; i < m; ++i) r[i] *= residual_scaling;
  return 0.5 * rho[0];
}

double RobustCost(const ceres::LossFunction* loss, int m, const double* r) {
  double s = 0.0;
  for (int i = 0; i < m; ++i) s += r[i] * r[i];
  if (loss == nullptr) return 0.5 * s;
  double rho[3];
  loss->Evaluate(s, rho);
  return 0.5 * rho[0];
}

}  // namespace fgs
