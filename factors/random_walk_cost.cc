#include "factors/random_walk_cost.h"

#include "factors/whitening.h"
#include "glog/logging.h"

namespace fgs {

RandomWalkCost::RandomWalkCost(const Eigen::MatrixXd& q_per_second, double dt)
    : n_(static_cast<int>(q_per_second.rows())) {
  CHECK_GT(dt, 0.0);
  Eigen::MatrixXd sqrt_info;
  CHECK(SqrtInformation(q_per_second * dt, &sqrt_info))
      << "random-walk Q is not SPD";
  l_.resize(static_cast<size_t>(n_) * n_);
  for (int i = 0; i < n_; ++i) {
    for (int j = 0; j < n_; ++j) l_[i * n_ + j] = sqrt_info(i, j);
  }
  set_num_residuals(n_);
  mutable_parameter_block_sizes()->assign(2, n_);
}

bool RandomWalkCost::Evaluate(double const* const* parameters,
                              double* residuals, double** jacobians) const {
  const double* sa = parameters[0];
  const double* sb = parameters[1];
  for (int i = 0; i < n_; ++i) {
    double r = 0.0;
    for (int j = 0; j < n_; ++j) r += l_[i * n_ + j] * (sb[j] - sa[j]);
    residuals[i] = r;
  }
  if (jacobians == nullptr) return true;
  const int size = n_ * n_;
  if (jacobians[0] != nullptr) {
    for (int k = 0; k < size; ++k) jacobians[0][k] = -l_[k];
  }
  if (jacobians[1] != nullptr) {
    for (int k = 0; k < size; ++k) jacobians[1][k] = l_[k];
  }
  return true;
}

Eigen::MatrixXd RandomWalkCost::sqrt_information() const {
  Eigen::MatrixXd l(n_, n_);
  for (int i = 0; i < n_; ++i) {
    for (int j = 0; j < n_; ++j) l(i, j) = l_[i * n_ + j];
  }
  return l;
}

ceres::CostFunction* MakeRandomWalkFactor(const Eigen::MatrixXd& q_per_second,
                                          double dt) {
  return new RandomWalkCost(q_per_second, dt);
}

}  // namespace fgs
