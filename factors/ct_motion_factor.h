// Coordinated-turn motion between the states x_a at t_a and x_b at t_b.
//
//   x = [p1 p2 v phi omega],   dt = t_b - t_a > 0
//   dp/dt = v [cos phi, sin phi],  dphi/dt = omega,
//   dv/dt = w_v,  domega/dt = w_omega,   white, densities q_v and q_omega.
//
// Only two noises drive five states, so the naive discretisation
// Q = G diag(q_v, q_omega) G^T dt is singular, and even the exact linearised
// one (Van Loan) loses rank when v = 0: a vehicle at rest cannot move
// sideways to first order. The factor instead whitens the exact transition
// density as a product of conditionals, each of which is non-degenerate:
//
// 1. Speed, heading and turn rate form a linear Gaussian system (a Wiener
//    process and an integrated Wiener process), exactly discretised:
//      dv = v_b - v_a,                       var  q_v dt
//      [dphi, domega] = [wrap(phi_b - phi_a - omega_a dt), omega_b - omega_a]
//                                            cov  q_omega [[dt^3/3, dt^2/2],
//                                                          [dt^2/2, dt    ]]
// 2. Given both end points, v(t) is a Brownian bridge (mean linear in t) and
//    phi(t) an integrated-Wiener bridge (mean: the cubic Hermite through
//    phi_a, omega_a, phi_b, omega_b). The position change is
//      e_p = (p_b - p_a) - integral_0^dt v(t) [cos phi(t), sin phi(t)] dt,
//    taken along the mean path (5-point Gauss-Legendre) and resolved into the
//    along-track and lateral axes of the mean heading at mid-interval, with
//    the bridges' variances
//      along:   q_v dt^3 / 12
//      lateral: q_omega dt^5 (vbar^2 / 720 + 31 q_v dt / 151200)
//    where vbar = (v_a + v_b)/2. The second lateral term is the variance of
//    the product of the two bridges, integral dv(t) dphi(t) dt: it keeps the
//    lateral variance positive at rest, where the first term vanishes. It is
//    the process's own variance, not a regulariser.
//
// Terms of order omega dt in the noise directions and the second-order mean
// shift of cos(dphi) are neglected; docs/factors.md gives the derivation.

#ifndef FGS_FACTORS_CT_MOTION_FACTOR_H_
#define FGS_FACTORS_CT_MOTION_FACTOR_H_

#include <cmath>

#include "Eigen/Core"
#include "ceres/autodiff_cost_function.h"
#include "factors/angles.h"

namespace fgs {

class CtMotionFactor {
 public:
  CtMotionFactor(double dt, double q_speed, double q_turn_rate);

  template <typename T>
  bool operator()(const T* xa, const T* xb, T* residual) const {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const T dv = xb[2] - xa[2];
    const T dphi = WrapAngle(xb[3] - xa[3] - xa[4] * T(dt_));
    const T domega = xb[4] - xa[4];
    // The end heading on the same branch as phi_a.
    const T phi_b = xa[3] + xa[4] * T(dt_) + dphi;

    // Mean path: v linear, phi the cubic Hermite on [0, dt].
    T dp[2] = {T(0.0), T(0.0)};
    for (int k = 0; k < kNodes; ++k) {
      const double s = node_[k];  // fraction of the interval
      const double h00 = 2 * s * s * s - 3 * s * s + 1;
      const double h10 = s * s * s - 2 * s * s + s;
      const double h01 = -2 * s * s * s + 3 * s * s;
      const double h11 = s * s * s - s * s;
      const T v = xa[2] + dv * T(s);
      const T phi = T(h00) * xa[3] + T(h10 * dt_) * xa[4] + T(h01) * phi_b +
                    T(h11 * dt_) * xb[4];
      dp[0] += T(weight_[k] * dt_) * v * cos(phi);
      dp[1] += T(weight_[k] * dt_) * v * sin(phi);
    }
    const T e1 = xb[0] - xa[0] - dp[0];
    const T e2 = xb[1] - xa[1] - dp[1];
    // Mid-interval heading of the Hermite mean: phi(dt/2).
    const T phi_mid = T(0.5) * (xa[3] + phi_b) + T(dt_ / 8.0) * (xa[4] - xb[4]);
    const T c = cos(phi_mid);
    const T s = sin(phi_mid);
    const T along = c * e1 + s * e2;
    const T lateral = -s * e1 + c * e2;
    const T vbar = T(0.5) * (xa[2] + xb[2]);
    const T lateral_var =
        T(q_turn_rate_ * dt5_) * (vbar * vbar / T(720.0) + T(product_term_));

    residual[0] = along * T(1.0 / along_std_);
    residual[1] = lateral / sqrt(lateral_var);
    residual[2] = dv * T(1.0 / speed_std_);
    residual[3] = T(turn_sqrt_info_(0, 0)) * dphi +
                  T(turn_sqrt_info_(0, 1)) * domega;
    residual[4] = T(turn_sqrt_info_(1, 1)) * domega;
    return true;
  }

  static ceres::CostFunction* Create(double dt, double q_speed,
                                     double q_turn_rate) {
    return new ceres::AutoDiffCostFunction<CtMotionFactor, 5, 5, 5>(
        new CtMotionFactor(dt, q_speed, q_turn_rate));
  }

 private:
  static constexpr int kNodes = 5;
  double node_[kNodes];
  double weight_[kNodes];
  double dt_;
  double dt5_;
  double q_turn_rate_;
  double product_term_;  // 31 q_v dt / 151200
  double along_std_;
  double speed_std_;
  Eigen::Matrix2d turn_sqrt_info_;
};

}  // namespace fgs

#endif  // FGS_FACTORS_CT_MOTION_FACTOR_H_
