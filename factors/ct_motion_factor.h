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
//    (docs/factors.md). C is computed in the axes of the mean heading at
//    mid-interval, [along, lateral], and turned into world axes; e_p is
//    whitened by the upper-triangular L with L^T L = C^-1.
//
// C depends on the state (through vbar and phibar). It is held at a
// reference point (state_dependent_noise.h): the solver sets it at the
// linearisation point, so that C is a constant of each solve and no
// estimate can lower its cost by inflating C. Without a reference, C is
// taken at the point of evaluation, without its derivative.
//
// Neglected: the second-order mean shift E[cos B_phi] - 1 and the
// non-Gaussian part of the product term. docs/factors.md gives the
// derivation.

#ifndef FGS_FACTORS_CT_MOTION_FACTOR_H_
#define FGS_FACTORS_CT_MOTION_FACTOR_H_

#include <cmath>
#include <memory>

#include "Eigen/Core"
#include "ceres/cost_function.h"
#include "factors/angles.h"
#include "factors/state_dependent_noise.h"

namespace fgs {

// The residual functor (automatic differentiation runs through the mean
// path only; the position whitening is a constant of each evaluation).
class CtMotionFactor {
 public:
  static constexpr int kNodes = 5;
  // The smallest ratio of the position covariance's two axis variances
  // (a model-error floor, docs/factors.md).
  static constexpr double kMinAxisRatio = 1e-4;

  // The position whitening, world axes: held (at a reference) or not.
  struct Whitening {
    bool held = false;
    Eigen::Matrix2d sqrt_information = Eigen::Matrix2d::Identity();
  };

  CtMotionFactor(double dt, double q_speed, double q_turn_rate,
                 const Whitening* whitening);

  template <typename T>
  bool operator()(const T* xa, const T* xb, T* residual) const {
    const T dv = xb[2] - xa[2];
    const T dphi = WrapAngle(xb[3] - xa[3] - xa[4] * T(dt_));
    const T domega = xb[4] - xa[4];
    T dp[2];
    MeanDisplacement<T>(xa, xb, dp, nullptr, nullptr, nullptr);
    const T e1 = xb[0] - xa[0] - dp[0];
    const T e2 = xb[1] - xa[1] - dp[1];
    Eigen::Matrix2d l = whitening_->sqrt_information;
    if (!whitening_->held) {
      const double a[5] = {ScalarPart(xa[0]), ScalarPart(xa[1]),
                           ScalarPart(xa[2]), ScalarPart(xa[3]),
                           ScalarPart(xa[4])};
      const double b[5] = {ScalarPart(xb[0]), ScalarPart(xb[1]),
                           ScalarPart(xb[2]), ScalarPart(xb[3]),
                           ScalarPart(xb[4])};
      if (!PositionSqrtInformation(a, b, &l)) return false;
    }
    residual[0] = T(l(0, 0)) * e1 + T(l(0, 1)) * e2;
    residual[1] = T(l(1, 1)) * e2;
    residual[2] = dv * T(1.0 / speed_std_);
    residual[3] =
        T(turn_sqrt_info_(0, 0)) * dphi + T(turn_sqrt_info_(0, 1)) * domega;
    residual[4] = T(turn_sqrt_info_(1, 1)) * domega;
    return true;
  }

  // The displacement along the mean path (speed linear, heading the cubic
  // Hermite through phi_a, omega_a, phi_b, omega_b on the branch of phi_a),
  // and optionally the speed and the heading's cosine and sine at the nodes.
  template <typename T>
  void MeanDisplacement(const T* xa, const T* xb, T* dp, T* node_v, T* node_cos,
                        T* node_sin) const {
    using std::cos;
    using std::sin;
    const T dv = xb[2] - xa[2];
    const T phi_b =
        xa[3] + xa[4] * T(dt_) + WrapAngle(xb[3] - xa[3] - xa[4] * T(dt_));
    dp[0] = T(0.0);
    dp[1] = T(0.0);
    for (int k = 0; k < kNodes; ++k) {
      const double s = node_[k];  // fraction of the interval
      double h[4];
      HeadingWeights(s, h);
      const T v = xa[2] + dv * T(s);
      const T phi =
          T(h[0]) * xa[3] + T(h[1]) * xa[4] + T(h[2]) * phi_b + T(h[3]) * xb[4];
      const T c = cos(phi), sn = sin(phi);
      dp[0] += T(weight_[k] * dt_) * v * c;
      dp[1] += T(weight_[k] * dt_) * v * sn;
      if (node_v != nullptr) {
        node_v[k] = v;
        node_cos[k] = c;
        node_sin[k] = sn;
      }
    }
  }

  // The residual of operator() and, where ja or jb is not null, its
  // Jacobian with respect to x_a or x_b (row-major 5 x 5), in closed form:
  // with u_k = [cos phi_k, sin phi_k], n_k = [-sin phi_k, cos phi_k] at the
  // nodes s_k, weights w_k and the Hermite basis h00, h10, h01, h11 of
  // phi_k = h00 phi_a + h10 dt omega_a + h01 phi_b + h11 dt omega_b,
  //   d dp / d v_a     = sum_k w_k dt (1 - s_k) u_k,
  //   d dp / d v_b     = sum_k w_k dt s_k u_k,
  //   d dp / d phi_a   = sum_k w_k dt v_k h00 n_k    (h10 dt for omega_a,
  //                                                  h01, h11 dt for b),
  // and e_p = p_b - p_a - dp. The position whitening is a constant here,
  // as in operator() (held, or taken at the point without its
  // derivative). tests/motion_factor_test.cc checks it against automatic
  // differentiation of operator().
  bool Evaluate(const double* xa, const double* xb, double* residual,
                double* ja, double* jb) const;

  // The upper-triangular L, L^T L = C^-1, of the position residual's
  // covariance C at the states xa, xb (world axes). False if C is not
  // positive definite there (a state that is not finite).
  bool PositionSqrtInformation(const double* xa, const double* xb,
                               Eigen::Matrix2d* l) const;

  double dt() const { return dt_; }

  // The mean heading at the fraction s of the interval, the cubic Hermite
  // phi(s) = h[0] phi_a + h[1] omega_a + h[2] phi_b + h[3] omega_b:
  // h = [h00(s), h10(s) dt, h01(s), h11(s) dt].
  void HeadingWeights(double s, double* h) const {
    h[0] = 2 * s * s * s - 3 * s * s + 1;
    h[1] = (s * s * s - 2 * s * s + s) * dt_;
    h[2] = -2 * s * s * s + 3 * s * s;
    h[3] = (s * s * s - s * s) * dt_;
  }

 private:
  // The mean heading at mid-interval, phibar(1/2), and its offsets from it
  // at the nodes, d_k = phibar(s_k) - phibar(1/2), formed from phi_b -
  // phi_a so that a heading of many turns loses no digits.
  void NodeHeadings(const double* xa, const double* xb, double* phi_mid,
                    double* offsets) const;

  double node_[kNodes];
  double weight_[kNodes];
  double dt_;
  double speed_std_;
  // The factors of the unit interval's W_kl (shared by every factor, in
  // ct_motion_factor.cc) in the three terms of C: q_v dt^3, q_omega dt^5
  // and q_v q_omega dt^6.
  double speed_scale_;
  double heading_scale_;
  double product_scale_;
  Eigen::Matrix2d turn_sqrt_info_;
  const Whitening* whitening_;
};

// The ct motion cost: the functor above, evaluated in closed form
// (CtMotionFactor::Evaluate), with its whitening held at a reference point
// (StateDependentNoise). Blocks: x_a, x_b.
class CtMotionCost final : public ceres::CostFunction,
                           public StateDependentNoise {
 public:
  CtMotionCost(double dt, double q_speed, double q_turn_rate);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    return factor_->Evaluate(parameters[0], parameters[1], residuals,
                             jacobians != nullptr ? jacobians[0] : nullptr,
                             jacobians != nullptr ? jacobians[1] : nullptr);
  }
  bool SetNoiseReference(double const* const* parameters) override;
  // r_p = L e_p under the previous reference becomes L' e_p (L upper
  // triangular); the other residuals do not depend on it.
  bool MoveNoiseReference(double const* const* parameters, double* residuals,
                          bool* rewhitened) override;

  const CtMotionFactor& factor() const { return *factor_; }

 private:
  std::unique_ptr<CtMotionFactor::Whitening> whitening_;
  std::unique_ptr<CtMotionFactor> factor_;
};

}  // namespace fgs

#endif  // FGS_FACTORS_CT_MOTION_FACTOR_H_
