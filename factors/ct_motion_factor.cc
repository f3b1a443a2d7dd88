#include "factors/ct_motion_factor.h"

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "glog/logging.h"

namespace fgs {

CtMotionFactor::CtMotionFactor(double dt, double q_speed, double q_turn_rate)
    : dt_(dt), q_turn_rate_(q_turn_rate) {
  CHECK_GT(dt, 0.0);
  CHECK_GT(q_speed, 0.0);
  CHECK_GT(q_turn_rate, 0.0);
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
  dt5_ = dt * dt * dt * dt * dt;
  product_term_ = 31.0 * q_speed * dt / 151200.0;
  along_std_ = std::sqrt(q_speed * dt * dt * dt / 12.0);
  speed_std_ = std::sqrt(q_speed * dt);
  Eigen::Matrix2d cov;
  cov << dt * dt * dt / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt;
  cov *= q_turn_rate;
  turn_sqrt_info_ = cov.inverse().llt().matrixU();
}

}  // namespace fgs
