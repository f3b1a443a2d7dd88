// The one motion prediction: the motion model's mean x_b from x_a over a
// motion cost, with its linearisation. Used by the filter of the initial
// guess, the sliding window's new states, the chi-square gate, and the
// starts from a truth or a table of states.
//
// The motion cost's whitened residual r(x_a, x_b) (factors/) is solved for
// r = 0 by Newton's method in x_b, seeded by the model's mean propagation;
// with A = dr/dx_a and B = dr/dx_b at the solution,
//
//   F = dx_b/dx_a = -B^-1 A,   Q = B^-1 B^-T
//
// (r is whitened, so B^-1 B^-T is the transition's covariance). A cost
// whose noise depends on the state has it held at (x_a, x_b) first.

#ifndef FGS_FACTORS_MOTION_PREDICTION_H_
#define FGS_FACTORS_MOTION_PREDICTION_H_

#include "Eigen/Core"
#include "Eigen/LU"
#include "ceres/cost_function.h"
#include "factors/motion_registry.h"

namespace fgs {

struct MotionPrediction {
  Eigen::VectorXd x;  // x_b, angles wrapped
  Eigen::MatrixXd F;
  Eigen::MatrixXd Q;

  // PredictMotion's scratch for a model of another dimension than 4 or 5
  // (those use fixed-size storage): a caller that reuses one
  // MotionPrediction allocates nothing once the sizes have been seen.
  struct Scratch {
    using RowMajor =
        Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    Eigen::VectorXd r, step;
    RowMajor a, b, b_inv;
    Eigen::PartialPivLU<RowMajor> lu;
  } scratch;
};

// False if the cost cannot be evaluated or Newton's method does not bring
// the whitened residual below 1e-9, or its step below the state's rounding
// (then *out holds the best x_b found, with its F and Q).
// The cost is not const: its held noise moves to (x_a, x_b).
bool PredictMotion(ceres::CostFunction* motion, const MotionModelInfo& model,
                   const double* x_a, double dt, MotionPrediction* out);

// Newton's method on the same residual for one end with the other held:
// x_b (later = true) or x_a, from its current value. Keeps the start and
// returns false if it fails.
bool SolveMotionEnd(const ceres::CostFunction& motion, int n,
                    const double* held, bool later, double* end);

}  // namespace fgs

#endif  // FGS_FACTORS_MOTION_PREDICTION_H_
