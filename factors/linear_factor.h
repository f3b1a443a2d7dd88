// A cost that is linear in its parameter blocks:
//
//   residual = r0 + sum_i J_i (x_i - x0_i)
//
// with the angle components of (x_i - x0_i) wrapped to (-pi, pi]. It carries
// Gaussian priors, the random-walk bias between-factor and the linear prior
// that marginalisation leaves behind (linearised at x0 and kept there).

#ifndef FGS_FACTORS_LINEAR_FACTOR_H_
#define FGS_FACTORS_LINEAR_FACTOR_H_

#include <vector>

#include "Eigen/Core"
#include "ceres/cost_function.h"

namespace fgs {

class LinearFactor : public ceres::CostFunction {
 public:
  struct Block {
    Eigen::MatrixXd jacobian;    // num_residuals x block size
    Eigen::VectorXd x0;          // linearisation point
    std::vector<bool> is_angle;  // empty: no angles in the block
  };

  LinearFactor(std::vector<Block> blocks, Eigen::VectorXd r0);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

  const std::vector<Block>& blocks() const { return blocks_; }
  const Eigen::VectorXd& r0() const { return r0_; }

 private:
  std::vector<Block> blocks_;
  Eigen::VectorXd r0_;
};

// Gaussian prior  x ~ N(mean, cov):  residual = L (x - mean),  L^T L = cov^-1.
// cov must be symmetric positive definite (checked by the caller).
ceres::CostFunction* MakeGaussianPrior(const Eigen::VectorXd& mean,
                                       const Eigen::MatrixXd& cov,
                                       const std::vector<bool>& is_angle = {});

}  // namespace fgs

#endif  // FGS_FACTORS_LINEAR_FACTOR_H_
