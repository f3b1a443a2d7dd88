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
  const int m = static_cast<int>(r0_.size());
  Eigen::Map<Eigen::VectorXd> r(residuals, m);
  r = r0_;
  for (size_t i = 0; i < blocks_.size(); ++i) {
    const Block& b = blocks_[i];
    const int size = static_cast<int>(b.x0.size());
    // r += J (x - x0), column by column: no temporary to allocate.
    for (int c = 0; c < size; ++c) {
      double dx = parameters[i][c] - b.x0[c];
      if (!b.is_angle.empty() && b.is_angle[c]) dx = WrapAngle(dx);
      r += b.jacobian.col(c) * dx;
    }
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

}  // namespace fgs
