#include "factors/ct_motion_factor.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "factors/state_types.h"
#include "glog/logging.h"

namespace fgs {
namespace {

constexpr int kNodes = 5;
using NodeMatrix = Eigen::Matrix<double, kNodes, kNodes>;

// cos d and sin d: for |d| <= 1/2 (a node's heading against the interval's
// middle, nearly always) by their Taylor series, whose truncation after
// d^16 and d^17 is below 1e-19, else by libm.
void SinCosNear(double d, double* c, double* s) {
  if (!(std::abs(d) <= 0.5)) {
    *c = std::cos(d);
    *s = std::sin(d);
    return;
  }
  // 1 / ((2k) (2k + 1)) and 1 / ((2k - 1) (2k)), k = 1 .. 8.
  static constexpr double kSin[8] = {1.0 / 6,   1.0 / 20,  1.0 / 42,
                                     1.0 / 72,  1.0 / 110, 1.0 / 156,
                                     1.0 / 210, 1.0 / 272};
  static constexpr double kCos[8] = {1.0 / 2,  1.0 / 12,  1.0 / 30,  1.0 / 56,
                                     1.0 / 90, 1.0 / 132, 1.0 / 182, 1.0 / 240};
  const double d2 = d * d;
  double sin_sum = 1.0, cos_sum = 1.0;
  for (int k = 7; k >= 0; --k) {
    sin_sum = 1.0 - d2 * kSin[k] * sin_sum;
    cos_sum = 1.0 - d2 * kCos[k] * cos_sum;
  }
  *s = d * sin_sum;
  *c = cos_sum;
}

// The bridges' covariance kernels on the unit interval (ct_motion_factor.h).
double SpeedKernel(double s, double t) { return std::min(s, t) - s * t; }
double HeadingKernel(double s, double t) {
  if (s > t) std::swap(s, t);
  return s * s * (1 - t) * (1 - t) * (3 * t - s - 2 * s * t) / 6.0;
}

// n-point Gauss-Legendre on [0, 1] (Newton on the Legendre polynomial).
void GaussLegendre(int n, std::vector<double>* x, std::vector<double>* w) {
  x->resize(n);
  w->resize(n);
  for (int i = 0; i < n; ++i) {
    double z = std::cos(kPi * (i + 0.75) / (n + 0.5));
    double dp = 0.0;
    for (int iter = 0; iter < 100; ++iter) {
      double p0 = 1.0, p1 = z;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * z * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (z * p1 - p0) / (z * z - 1.0);
      const double step = p1 / dp;
      z -= step;
      if (std::abs(step) < 1e-16) break;
    }
    (*x)[i] = 0.5 * (1.0 - z);
    (*w)[i] = 1.0 / ((1.0 - z * z) * dp * dp);  // 2/((1-z^2)P'^2), halved
  }
}

// W_kl = int_0^1 int_0^1 kernel(s, t) l_k(s) l_l(t) ds dt, with l_k the
// Lagrange basis of the nodes. The kernels are polynomials on each side of
// s = t, so mapping the triangle s < t to the square (s = t xi) and using
// 12-point Gauss-Legendre (exact to degree 23) makes this exact.
NodeMatrix KernelWeights(const double* nodes,
                         double (*kernel)(double, double)) {
  std::vector<double> gx, gw;
  GaussLegendre(12, &gx, &gw);
  auto basis = [&](int k, double s) {
    double b = 1.0;
    for (int m = 0; m < kNodes; ++m) {
      if (m != k) b *= (s - nodes[m]) / (nodes[k] - nodes[m]);
    }
    return b;
  };
  NodeMatrix w = NodeMatrix::Zero();
  for (size_t a = 0; a < gx.size(); ++a) {
    for (size_t b = 0; b < gx.size(); ++b) {
      const double t = gx[a], s = t * gx[b];
      const double weight = gw[a] * gw[b] * t * kernel(s, t);
      for (int k = 0; k < kNodes; ++k) {
        for (int l = 0; l < kNodes; ++l) {
          // Both triangles: the kernel is symmetric.
          w(k, l) +=
              weight * (basis(k, s) * basis(l, t) + basis(l, s) * basis(k, t));
        }
      }
    }
  }
  return w;
}

struct UnitWeights {
  NodeMatrix speed, heading, product;
};

const UnitWeights& Weights(const double* nodes) {
  static const UnitWeights weights = [nodes] {
    UnitWeights u;
    u.speed = KernelWeights(nodes, &SpeedKernel);
    u.heading = KernelWeights(nodes, &HeadingKernel);
    u.product = KernelWeights(nodes, [](double s, double t) {
      return SpeedKernel(s, t) * HeadingKernel(s, t);
    });
    return u;
  }();
  return weights;
}

}  // namespace

CtMotionFactor::CtMotionFactor(double dt, double q_speed, double q_turn_rate,
                               const Whitening* whitening)
    : dt_(dt), whitening_(whitening) {
  CHECK_GT(dt, 0.0);
  CHECK_GT(q_speed, 0.0);
  CHECK_GT(q_turn_rate, 0.0);
  CHECK(whitening != nullptr);
  // 5-point Gauss-Legendre on [0, 1].
  const double x[kNodes] = {-0.9061798459386640, -0.5384693101056831, 0.0,
                            0.5384693101056831, 0.9061798459386640};
  const double w[kNodes] = {0.2369268850561891, 0.4786286704993665,
                            0.5688888888888889, 0.4786286704993665,
                            0.2369268850561891};
  for (int k = 0; k < kNodes; ++k) {
    node_[k] = 0.5 * (x[k] + 1.0);
    weight_[k] = 0.5 * w[k];
  }
  const double dt3 = dt * dt * dt;
  speed_scale_ = q_speed * dt3;
  heading_scale_ = q_turn_rate * dt3 * dt * dt;
  product_scale_ = q_speed * q_turn_rate * dt3 * dt3;
  speed_std_ = std::sqrt(q_speed * dt);
  Eigen::Matrix2d cov;
  cov << dt * dt * dt / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt;
  cov *= q_turn_rate;
  turn_sqrt_info_ = cov.inverse().llt().matrixU();
}

void CtMotionFactor::NodeHeadings(const double* xa, const double* xb,
                                  double* phi_mid, double* offsets) const {
  const double turn = xa[4] * dt_ + WrapAngle(xb[3] - xa[3] - xa[4] * dt_);
  // phibar(s) = phi_a + h[1] omega_a + h[2] (phi_b - phi_a) + h[3] omega_b
  // (h[0] + h[2] = 1); at s = 1/2, h = [1/2, dt/8, 1/2, -dt/8].
  const double mid = dt_ / 8.0 * (xa[4] - xb[4]) + 0.5 * turn;
  *phi_mid = xa[3] + mid;
  for (int k = 0; k < kNodes; ++k) {
    double h[4];
    HeadingWeights(node_[k], h);
    offsets[k] = h[1] * xa[4] + h[2] * turn + h[3] * xb[4] - mid;
  }
}

bool CtMotionFactor::PositionSqrtInformation(const double* xa, const double* xb,
                                             Eigen::Matrix2d* l) const {
  double phi_mid, d[kNodes];
  NodeHeadings(xa, xb, &phi_mid, d);
  const double c = std::cos(phi_mid), s = std::sin(phi_mid);
  // C in the mid-heading axes: u_k = [cos d_k, sin d_k], n_k = [-sin d_k,
  // cos d_k], d_k = phibar(s_k) - phi_mid. With a = cos d, b = sin d and
  // va = vbar a, vb = vbar b at the nodes:
  //   c_aa = a.Wu a + vb.Wh vb + b.Wp b
  //   c_al = a.Wu b - vb.Wh va - b.Wp a
  //   c_ll = b.Wu b + va.Wh va + a.Wp a
  Eigen::Matrix<double, kNodes, 1> a, b, va, vb;
  for (int k = 0; k < kNodes; ++k) {
    SinCosNear(d[k], &a[k], &b[k]);
    const double v = xa[2] + (xb[2] - xa[2]) * node_[k];
    va[k] = v * a[k];
    vb[k] = v * b[k];
  }
  // The unit interval's weights, shared by every factor, and this one's
  // scales.
  const UnitWeights& unit = Weights(node_);
  const Eigen::Matrix<double, kNodes, 1> wu_a = unit.speed * a,
                                         wu_b = unit.speed * b,
                                         wh_va = unit.heading * va,
                                         wh_vb = unit.heading * vb,
                                         wp_a = unit.product * a,
                                         wp_b = unit.product * b;
  const double c_aa = speed_scale_ * a.dot(wu_a) +
                      heading_scale_ * vb.dot(wh_vb) +
                      product_scale_ * b.dot(wp_b);
  const double c_al = speed_scale_ * a.dot(wu_b) -
                      heading_scale_ * vb.dot(wh_va) -
                      product_scale_ * b.dot(wp_a);
  const double c_ll = speed_scale_ * b.dot(wu_b) +
                      heading_scale_ * va.dot(wh_va) +
                      product_scale_ * a.dot(wp_a);
  // The model-error floor: neither axis's variance below kMinAxisRatio of
  // the other's (at rest the exact lateral variance is ~1e-8 of the
  // along-track one, a factor 1e4 stiffer than any other in the graph).
  const double floor_ll = kMinAxisRatio * c_aa - c_ll;
  const double floor_aa = kMinAxisRatio * c_ll - c_aa;
  const double add_ll = floor_ll > 0.0 ? floor_ll : 0.0;
  const double add_aa = floor_aa > 0.0 ? floor_aa : 0.0;
  // e_axes = M e_world, M = [[c, s], [-s, c]]: C_world = M^T C_axes M,
  //   w00 = a c^2 - 2 b c s + l s^2,  w11 = a s^2 + 2 b c s + l c^2,
  //   w01 = (a - l) c s + b (c^2 - s^2)
  // with C_axes = [[a, b], [b, l]].
  const double ca = c_aa + add_aa, cl = c_ll + add_ll;
  const double cs = c * s, cc = c * c, ss = s * s;
  const double w00 = ca * cc - 2.0 * c_al * cs + cl * ss;
  const double w11 = ca * ss + 2.0 * c_al * cs + cl * cc;
  const double w01 = (ca - cl) * cs + c_al * (cc - ss);
  // L = U with U^T U = C_world^-1 (upper): with det = w00 w11 - w01^2,
  //   U = [[sqrt(w11 / det), -w01 / sqrt(w11 det)], [0, 1 / sqrt(w11)]].
  const double det = w00 * w11 - w01 * w01;
  if (!(w11 > 0.0) || !(det > 0.0) || !std::isfinite(w00 + w11 + det)) {
    return false;
  }
  const double root_w11 = std::sqrt(w11), root_det = std::sqrt(det);
  (*l)(0, 0) = root_w11 / root_det;
  (*l)(0, 1) = -w01 / (root_w11 * root_det);
  (*l)(1, 0) = 0.0;
  (*l)(1, 1) = 1.0 / root_w11;
  return l->allFinite();
}

bool CtMotionFactor::Evaluate(const double* xa, const double* xb,
                              double* residual, double* ja, double* jb) const {
  Eigen::Matrix2d l = whitening_->sqrt_information;
  if (!whitening_->held && !PositionSqrtInformation(xa, xb, &l)) return false;
  const double dv = xb[2] - xa[2];
  const double dphi = WrapAngle(xb[3] - xa[3] - xa[4] * dt_);
  const double domega = xb[4] - xa[4];
  // The nodes' headings as the middle's plus a small offset: one sincos.
  double phi_mid, offsets[kNodes];
  NodeHeadings(xa, xb, &phi_mid, offsets);
  const double c_mid = std::cos(phi_mid), s_mid = std::sin(phi_mid);
  // dp, and its derivatives by v_a, v_b, phi_a, omega_a, phi_b, omega_b.
  double dp[2] = {0.0, 0.0};
  double d[6][2] = {};
  for (int k = 0; k < kNodes; ++k) {
    const double s = node_[k];
    double h[4];
    HeadingWeights(s, h);
    const double v = xa[2] + dv * s;
    double cd, sd;
    SinCosNear(offsets[k], &cd, &sd);
    const double c = c_mid * cd - s_mid * sd, sn = s_mid * cd + c_mid * sd;
    const double w = weight_[k] * dt_;
    dp[0] += w * v * c;
    dp[1] += w * v * sn;
    if (ja == nullptr && jb == nullptr) continue;
    const double wv = w * v;
    d[0][0] += w * (1.0 - s) * c;
    d[0][1] += w * (1.0 - s) * sn;
    d[1][0] += w * s * c;
    d[1][1] += w * s * sn;
    for (int j = 0; j < 4; ++j) {
      d[2 + j][0] -= wv * h[j] * sn;
      d[2 + j][1] += wv * h[j] * c;
    }
  }
  const double e1 = xb[0] - xa[0] - dp[0];
  const double e2 = xb[1] - xa[1] - dp[1];
  const Eigen::Matrix2d& t = turn_sqrt_info_;
  residual[0] = l(0, 0) * e1 + l(0, 1) * e2;
  residual[1] = l(1, 1) * e2;
  residual[2] = dv * (1.0 / speed_std_);
  residual[3] = t(0, 0) * dphi + t(0, 1) * domega;
  residual[4] = t(1, 1) * domega;
  // Row-major 5 x 5: de = -d dp for the speed, heading and turn rate
  // columns, -+ I for the positions.
  auto fill = [&](double* jac, double sign, int v_col, int phi_col,
                  int omega_col) {
    std::fill(jac, jac + 25, 0.0);
    double de[5][2] = {{sign, 0.0},
                       {0.0, sign},
                       {-d[v_col][0], -d[v_col][1]},
                       {-d[phi_col][0], -d[phi_col][1]},
                       {-d[omega_col][0], -d[omega_col][1]}};
    for (int c = 0; c < 5; ++c) {
      jac[0 * 5 + c] = l(0, 0) * de[c][0] + l(0, 1) * de[c][1];
      jac[1 * 5 + c] = l(1, 1) * de[c][1];
    }
    jac[2 * 5 + 2] = sign / speed_std_;
  };
  if (ja != nullptr) {
    fill(ja, -1.0, 0, 2, 3);
    ja[3 * 5 + 3] = -t(0, 0);
    ja[3 * 5 + 4] = -t(0, 0) * dt_ - t(0, 1);
    ja[4 * 5 + 4] = -t(1, 1);
  }
  if (jb != nullptr) {
    fill(jb, 1.0, 1, 4, 5);
    jb[3 * 5 + 3] = t(0, 0);
    jb[3 * 5 + 4] = t(0, 1);
    jb[4 * 5 + 4] = t(1, 1);
  }
  return true;
}

CtMotionCost::CtMotionCost(double dt, double q_speed, double q_turn_rate)
    : whitening_(std::make_unique<CtMotionFactor::Whitening>()),
      factor_(std::make_unique<CtMotionFactor>(dt, q_speed, q_turn_rate,
                                               whitening_.get())) {
  set_num_residuals(5);
  mutable_parameter_block_sizes()->assign({5, 5});
}

bool CtMotionCost::SetNoiseReference(double const* const* parameters) {
  Eigen::Matrix2d l;
  if (!factor_->PositionSqrtInformation(parameters[0], parameters[1], &l)) {
    return false;
  }
  whitening_->sqrt_information = l;
  whitening_->held = true;
  return true;
}

bool CtMotionCost::MoveNoiseReference(double const* const* parameters,
                                      double* residuals, bool* rewhitened) {
  *rewhitened = false;
  const CtMotionFactor::Whitening before = *whitening_;
  if (!SetNoiseReference(parameters)) return false;
  if (residuals == nullptr || !before.held) return true;
  const Eigen::Matrix2d& a = before.sqrt_information;
  const Eigen::Matrix2d& b = whitening_->sqrt_information;
  // e_p from L e_p, back-substituted.
  const double e2 = residuals[1] / a(1, 1);
  const double e1 = (residuals[0] - a(0, 1) * e2) / a(0, 0);
  if (!std::isfinite(e1) || !std::isfinite(e2)) return true;
  residuals[0] = b(0, 0) * e1 + b(0, 1) * e2;
  residuals[1] = b(1, 1) * e2;
  *rewhitened = true;
  return true;
}

ceres::CostFunction* CtState::CreateMotionCost(double dt, const double* noise) {
  return new CtMotionCost(dt, noise[0], noise[1]);
}

}  // namespace fgs
