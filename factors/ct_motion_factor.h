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
// 2. Given both end points, v(t) = vbar(t) + B_v(t) with B_v a Brownian
//    bridge (mean vbar linear in t), and phi(t) = phibar(t) + B_phi(t) with
//    B_phi an integrated-Wiener bridge (mean phibar: the cubic Hermite
//    through phi_a, omega_a, phi_b, omega_b). B_v and B_phi are independent
//    and independent of the end points. The position residual is
//      e_p = (p_b - p_a) - integral_0^dt vbar [cos phibar, sin phibar] dt
//    (the mean path, 5-point Gauss-Legendre), and to first order in each
//    bridge (keeping their product, which matters at rest)
//      e_p = integral_0^dt [B_v u + vbar B_phi n + B_v B_phi n] dt,
//    with u(t) = [cos phibar, sin phibar], n(t) = [-sin phibar, cos phibar].
//    Its covariance, with s = t/dt and the unit-interval kernels
//      k_v(s, s')   = min(s, s') - s s'                 (Brownian bridge)
//      k_phi(s, s') = s^2 (1-s')^2 (3s' - s - 2 s s') / 6,  s <= s'
//                     (integrated Wiener bridge, value and slope pinned),
//    is
//      C = q_v dt^3    int int k_v   u(s) u(s')^T
//        + q_omega dt^5 int int k_phi vbar(s) vbar(s') n(s) n(s')^T
//        + q_v q_omega dt^6 int int k_v k_phi n(s) n(s')^T.
//    The integrals are taken by interpolating u, vbar n and n at the same
//    five nodes: int int k f(s) g(s')^T ~ sum_kl W_kl f_k g_l^T, W_kl =
//    int int k l_k(s) l_l(s') with l_k the Lagrange basis of the nodes (W is
//    computed once, exactly, in ct_motion_factor.cc). For a straight path
//    (u constant) C is diag(q_v dt^3 / 12, q_omega dt^5 (vbar^2 / 720 +
//    dv^2 / 100800) + 31 q_v q_omega dt^6 / 151200) in the along/lateral
//    axes. The product term keeps C positive definite at rest; the rotation
//    of u along a turning mean path carries the speed bridge into the
//    lateral axis, which at rest is the larger part of the lateral spread
//    (tests/motion_factor_test.cc: with the straight-path variance alone the
//    whitened lateral residual had variance 2.8 at rest, 41 turning at
//    rest and 2.4 in a fast turn; docs/factors.md). e_p is resolved into
//    the axes of the mean heading at mid-interval, [along, lateral], and
//    whitened by the upper-triangular L with L^T L = C^-1 (C in those axes).
//
// Neglected: the second-order mean shift E[cos B_phi] - 1 and the
// non-Gaussian part of the product term. C depends on the state (through
// vbar and phibar); the factor whitens with it but, as usual for least
// squares, without the log det C term of the negative log-density.
// docs/factors.md gives the derivation.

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
    T node_v[kNodes], node_cos[kNodes], node_sin[kNodes];
    for (int k = 0; k < kNodes; ++k) {
      const double s = node_[k];  // fraction of the interval
      const double h00 = 2 * s * s * s - 3 * s * s + 1;
      const double h10 = s * s * s - 2 * s * s + s;
      const double h01 = -2 * s * s * s + 3 * s * s;
      const double h11 = s * s * s - s * s;
      const T v = xa[2] + dv * T(s);
      const T phi = T(h00) * xa[3] + T(h10 * dt_) * xa[4] + T(h01) * phi_b +
                    T(h11 * dt_) * xb[4];
      node_v[k] = v;
      node_cos[k] = cos(phi);
      node_sin[k] = sin(phi);
      dp[0] += T(weight_[k] * dt_) * v * node_cos[k];
      dp[1] += T(weight_[k] * dt_) * v * node_sin[k];
    }
    const T e1 = xb[0] - xa[0] - dp[0];
    const T e2 = xb[1] - xa[1] - dp[1];
    // Mid-interval heading of the Hermite mean: phi(dt/2).
    const T phi_mid = T(0.5) * (xa[3] + phi_b) + T(dt_ / 8.0) * (xa[4] - xb[4]);
    const T c = cos(phi_mid);
    const T s = sin(phi_mid);
    const T along = c * e1 + s * e2;
    const T lateral = -s * e1 + c * e2;
    // C in the mid-heading axes: u_k = [cos d_k, sin d_k], n_k = [-sin d_k,
    // cos d_k], d_k = phibar(s_k) - phi_mid.
    // With a = cos d, b = sin d and va = vbar a, vb = vbar b at the nodes:
    //   c_aa = a.Wu a + vb.Wh vb + b.Wp b
    //   c_al = a.Wu b - vb.Wh va - b.Wp a
    //   c_ll = b.Wu b + va.Wh va + a.Wp a
    T a[kNodes], b[kNodes], va[kNodes], vb[kNodes];
    for (int k = 0; k < kNodes; ++k) {
      a[k] = node_cos[k] * c + node_sin[k] * s;
      b[k] = node_sin[k] * c - node_cos[k] * s;
      va[k] = node_v[k] * a[k];
      vb[k] = node_v[k] * b[k];
    }
    T c_aa(0.0), c_al(0.0), c_ll(0.0);
    for (int k = 0; k < kNodes; ++k) {
      T wu_a(0.0), wu_b(0.0), wh_va(0.0), wh_vb(0.0), wp_a(0.0), wp_b(0.0);
      for (int l = 0; l < kNodes; ++l) {
        wu_a += speed_weight_(k, l) * a[l];
        wu_b += speed_weight_(k, l) * b[l];
        wh_va += heading_weight_(k, l) * va[l];
        wh_vb += heading_weight_(k, l) * vb[l];
        wp_a += product_weight_(k, l) * a[l];
        wp_b += product_weight_(k, l) * b[l];
      }
      c_aa += a[k] * wu_a + vb[k] * wh_vb + b[k] * wp_b;
      c_al += a[k] * wu_b - vb[k] * wh_va - b[k] * wp_a;
      c_ll += b[k] * wu_b + va[k] * wh_va + a[k] * wp_a;
    }
    // L^T L = C^-1, L upper: lateral / sqrt(c_ll), and along given lateral.
    const T lateral_std = sqrt(c_ll);
    const T gain = c_al / c_ll;
    const T along_given_lateral_std = sqrt(c_aa - gain * c_al);

    residual[0] = (along - gain * lateral) / along_given_lateral_std;
    residual[1] = lateral / lateral_std;
    residual[2] = dv * T(1.0 / speed_std_);
    residual[3] =
        T(turn_sqrt_info_(0, 0)) * dphi + T(turn_sqrt_info_(0, 1)) * domega;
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
  double speed_std_;
  // W_kl of the three terms of C, with their factors q_v dt^3,
  // q_omega dt^5 and q_v q_omega dt^6.
  Eigen::Matrix<double, kNodes, kNodes> speed_weight_;
  Eigen::Matrix<double, kNodes, kNodes> heading_weight_;
  Eigen::Matrix<double, kNodes, kNodes> product_weight_;
  Eigen::Matrix2d turn_sqrt_info_;
};

}  // namespace fgs

#endif  // FGS_FACTORS_CT_MOTION_FACTOR_H_
