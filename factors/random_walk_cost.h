// The random-walk between-factor on consecutive blocks of a drifting bias:
//
//   s_b = s_a + q,   q ~ N(0, Q dt),
//   r = L (s_b - s_a),   L^T L = (Q dt)^-1,
//   dr/ds_a = -L,   dr/ds_b = L.
//
// L is the upper-triangular square-root information (whitening.h). The
// cost keeps L's n x n values and nothing else: a drifting bias has one
// such factor per block, often one per state.

#ifndef FGS_FACTORS_RANDOM_WALK_COST_H_
#define FGS_FACTORS_RANDOM_WALK_COST_H_

#include <vector>

#include "Eigen/Core"
#include "ceres/cost_function.h"

namespace fgs {

class RandomWalkCost final : public ceres::CostFunction {
 public:
  // q_per_second (Q) symmetric positive definite and dt > 0: the caller's
  // check (the setup's parser checks Q; the graph's times ascend).
  RandomWalkCost(const Eigen::MatrixXd& q_per_second, double dt);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

  // L, n x n.
  Eigen::MatrixXd sqrt_information() const;

 private:
  int n_;
  std::vector<double> l_;  // L, row-major
};

// The same, as a cost function the caller owns.
ceres::CostFunction* MakeRandomWalkFactor(const Eigen::MatrixXd& q_per_second,
                                          double dt);

}  // namespace fgs

#endif  // FGS_FACTORS_RANDOM_WALK_COST_H_
