#include "factors/linear_factor.h"

#include <utility>

#include "factors/angles.h"
#include "factors/whitening.h"
#include "glog/logging.h"

namespace fgs {

LinearFactor::LinearFactor(std::vector<Block> blocks, Eigen::VectorXd r0)
    : blocks_(std::move(blocks)), r0_(std::move(r0)) {
  set_num_residuals(static_cast<int>(r0_.size()));
  for (const Block& b : blocks_) {
    CHECK_EQ(b.jacobian.rows(), r0_.size());
    CHECK_EQ(b.jacobian.cols(), b.x0.size());
    CHECK(b.is_angle.empty() ||
          static_cast<Eigen::Index>(b.is_angle.size()) == b.x0.size());
    mutable_parameter_block_sizes()->push_back(static_cast<int>(b.x0.size()));
  }
}

bool LinearFactor::Evaluate(double const* const* parameters, double* residuals,
                            double** jacobians) const {
  Eigen::Map<Eigen::VectorXd> r(residuals, r0_.size());
  r = r0_;
  for (size_t i = 0; i < blocks_.size(); ++i) {
    const Block& b = blocks_[i];
    Eigen::VectorXd dx =
        Eigen::Map<const Eigen::VectorXd>(parameters[i], b.x0.size()) - b.x0;
    for (size_t j = 0; j < b.is_angle.size(); ++j) {
      if (b.is_angle[j]) dx[j] = WrapAngle(dx[j]);
    }
    r += b.jacobian * dx;
    if (jacobians != nullptr && jacobians[i] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                               Eigen::RowMajor>>(jacobians[i], r0_.size(),
                                                 b.x0.size()) = b.jacobian;
    }
  }
  return true;
}

ceres::CostFunction* MakeGaussianPrior(const Eigen::VectorXd& mean,
                                       const Eigen::MatrixXd& cov,
                                       const std::vector<bool>& is_angle) {
  Eigen::MatrixXd sqrt_info;
  CHECK(SqrtInformation(cov, &sqrt_info)) << "prior covariance is not SPD";
  std::vector<LinearFactor::Block> blocks(1);
  blocks[0].jacobian = sqrt_info;
  blocks[0].x0 = mean;
  blocks[0].is_angle = is_angle;
  return new LinearFactor(std::move(blocks),
                          Eigen::VectorXd::Zero(mean.size()));
}

ceres::CostFunction* MakeRandomWalkFactor(const Eigen::MatrixXd& q_per_second,
                                          double dt) {
  CHECK_GT(dt, 0.0);
  Eigen::MatrixXd sqrt_info;
  CHECK(SqrtInformation(q_per_second * dt, &sqrt_info))
      << "random-walk Q is not SPD";
  const int n = static_cast<int>(q_per_second.rows());
  std::vector<LinearFactor::Block> blocks(2);
  blocks[0].jacobian = -sqrt_info;
  blocks[0].x0 = Eigen::VectorXd::Zero(n);
  blocks[1].jacobian = sqrt_info;
  blocks[1].x0 = Eigen::VectorXd::Zero(n);
  return new LinearFactor(std::move(blocks), Eigen::VectorXd::Zero(n));
}

}  // namespace fgs
