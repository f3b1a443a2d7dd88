#include "factors/cv_motion_factor.h"

#include "Eigen/Cholesky"
#include "factors/state_types.h"
#include "glog/logging.h"

namespace fgs {

CvMotionFactor::CvMotionFactor(double dt, double q) : dt_(dt) {
  CHECK_GT(dt, 0.0);
  CHECK_GT(q, 0.0);
  Eigen::Matrix4d info = Eigen::Matrix4d::Zero();
  const double a = 12.0 / (q * dt * dt * dt);
  const double b = -6.0 / (q * dt * dt);
  const double c = 4.0 / (q * dt);
  for (int i = 0; i < 2; ++i) {
    info(i, i) = a;
    info(i, i + 2) = info(i + 2, i) = b;
    info(i + 2, i + 2) = c;
  }
  sqrt_information_ = info.llt().matrixU();
}

CvMotionCost::CvMotionCost(double dt, double q) {
  const CvMotionFactor factor(dt, q);
  const Eigen::Matrix4d& l = factor.sqrt_information();
  dt_ = factor.dt();
  a_ = l(0, 0);
  b_ = l(0, 2);
  c_ = l(2, 2);
}

Eigen::Matrix4d CvMotionFactor::Transition(double dt) {
  Eigen::Matrix4d f = Eigen::Matrix4d::Identity();
  f(0, 2) = f(1, 3) = dt;
  return f;
}

Eigen::Matrix4d CvMotionFactor::ProcessNoise(double dt, double q) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  for (int i = 0; i < 2; ++i) {
    m(i, i) = q * dt * dt * dt / 3.0;
    m(i, i + 2) = m(i + 2, i) = q * dt * dt / 2.0;
    m(i + 2, i + 2) = q * dt;
  }
  return m;
}

ceres::CostFunction* CvState::CreateMotionCost(double dt, const double* noise) {
  return CvMotionFactor::Create(dt, noise[0]);
}

}  // namespace fgs
