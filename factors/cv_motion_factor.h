// Constant-velocity motion between the states x_a at t_a and x_b at t_b.
//
//   x = [p1 p2 v1 v2],  dt = t_b - t_a > 0,
//   x_b = F x_a + w,   w ~ N(0, Q),
//   F = [[I, dt I], [0, I]],
//   Q = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]]
//
// the exact discretisation of white-noise acceleration of spectral density q
// on each axis. The residual is  L (x_b - F x_a),  L^T L = Q^-1, with
//   Q^-1 = (1/q) [[12/dt^3 I, -6/dt^2 I], [-6/dt^2 I, 4/dt I]].

#ifndef FGS_FACTORS_CV_MOTION_FACTOR_H_
#define FGS_FACTORS_CV_MOTION_FACTOR_H_

#include "Eigen/Core"
#include "ceres/autodiff_cost_function.h"
#include "ceres/sized_cost_function.h"

namespace fgs {

class CvMotionFactor {
 public:
  CvMotionFactor(double dt, double q);

  template <typename T>
  bool operator()(const T* xa, const T* xb, T* residual) const {
    T e[4];
    e[0] = xb[0] - xa[0] - T(dt_) * xa[2];
    e[1] = xb[1] - xa[1] - T(dt_) * xa[3];
    e[2] = xb[2] - xa[2];
    e[3] = xb[3] - xa[3];
    for (int i = 0; i < 4; ++i) {
      residual[i] = T(0.0);
      for (int j = i; j < 4; ++j)
        residual[i] += T(sqrt_information_(i, j)) * e[j];
    }
    return true;
  }

  // The cost with analytic Jacobians (CvMotionCost, below).
  static ceres::CostFunction* Create(double dt, double q);
  // The same cost by automatic differentiation of operator().
  static ceres::CostFunction* CreateAutoDiff(double dt, double q) {
    return new ceres::AutoDiffCostFunction<CvMotionFactor, 4, 4, 4>(
        new CvMotionFactor(dt, q));
  }

  double dt() const { return dt_; }
  // L, upper triangular, L^T L = Q^-1.
  const Eigen::Matrix4d& sqrt_information() const { return sqrt_information_; }

  // The discrete transition and process noise, for filters and simulation.
  static Eigen::Matrix4d Transition(double dt);
  static Eigen::Matrix4d ProcessNoise(double dt, double q);

 private:
  double dt_;
  Eigen::Matrix4d sqrt_information_;
};

// The cv motion cost with its Jacobians in closed form (see above).
// L has the pattern of two axes with the same (p, v) factor,
//   [[a, 0, b, 0], [0, a, 0, b], [0, 0, c, 0], [0, 0, 0, c]],
// so the cost keeps a, b, c (a motion factor per state: 24 bytes instead of
// 128) and evaluates with the full L rebuilt on the stack, the same
// arithmetic as from the full matrix (tests/batch_solver_path_test.cc
// compares the two).
class CvMotionCost final : public ceres::SizedCostFunction<4, 4, 4> {
 public:
  CvMotionCost(double dt, double q);

  bool Evaluate(double const* const* parameters, double* residual,
                double** jacobians) const override {
    const double full[16] = {a_,  0.0, b_, 0.0, 0.0, a_,  0.0, b_,
                             0.0, 0.0, c_, 0.0, 0.0, 0.0, 0.0, c_};
    const double* xa = parameters[0];
    const double* xb = parameters[1];
    const double e[4] = {xb[0] - xa[0] - dt_ * xa[2],
                         xb[1] - xa[1] - dt_ * xa[3], xb[2] - xa[2],
                         xb[3] - xa[3]};
    for (int i = 0; i < 4; ++i) {
      double r = 0.0;
      for (int j = i; j < 4; ++j) r += full[4 * i + j] * e[j];
      residual[i] = r;
    }
    if (jacobians == nullptr) return true;
    if (jacobians[0] != nullptr) {  // -L F, row-major
      double* ja = jacobians[0];
      for (int i = 0; i < 4; ++i) {
        const double* l = &full[4 * i];
        ja[4 * i + 0] = -l[0];
        ja[4 * i + 1] = -l[1];
        ja[4 * i + 2] = -(l[2] + dt_ * l[0]);
        ja[4 * i + 3] = -(l[3] + dt_ * l[1]);
      }
    }
    if (jacobians[1] != nullptr) {  // L, row-major
      for (int k = 0; k < 16; ++k) jacobians[1][k] = full[k];
    }
    return true;
  }

 private:
  double dt_ = 0.0;
  double a_ = 0.0, b_ = 0.0, c_ = 0.0;  // L's entries (above)
};

inline ceres::CostFunction* CvMotionFactor::Create(double dt, double q) {
  return new CvMotionCost(dt, q);
}

}  // namespace fgs

#endif  // FGS_FACTORS_CV_MOTION_FACTOR_H_
