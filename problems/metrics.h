// Accuracy and consistency of estimates against a truth: position and
// velocity RMSE, and the normalised estimation error squared (NEES)
//   e = wrap(x_hat - x),  NEES = e^T P^-1 e
// over the components the truth gives. Over N rows of d components the
// average NEES has the 95 % interval [chi2_{0.025}(N d), chi2_{0.975}(N d)] / N
// when the errors are independent and the covariances honest.

#ifndef FGS_PROBLEMS_METRICS_H_
#define FGS_PROBLEMS_METRICS_H_

#include "Eigen/Core"
#include "problems/status.h"
#include "problems/trajectory.h"

namespace fgs {

// The p-quantile of the chi-square distribution with k degrees of freedom.
double ChiSquareQuantile(double p, double k);

// e^T P^-1 e over the components in `components` (angles per `is_angle`).
double Nees(const Eigen::VectorXd& error, const Eigen::MatrixXd& P,
            const std::vector<int>& components);

struct Evaluation {
  int rows = 0;              // truth rows matched by an estimate
  double position_rmse = 0;  // sqrt(mean |p_hat - p|^2)
  bool has_velocity = false;
  double velocity_rmse = 0;  // cv: [v1 v2]; ct: v [cos phi, sin phi]
  bool has_heading = false;
  double heading_rmse = 0;  // ct, wrapped
  int nees_dof = 0;         // components per row
  double nees_mean = 0;
  double nees_low = 0, nees_high = 0;  // 95 % interval of the mean
};

// Matches truth rows to estimate rows at the same time (to 1e-9 s). state_is_ct
// selects the velocity and angle conventions; it is inferred from the
// estimates' dimension (5: ct) when the estimates table is given.
Status EvaluateEstimates(const StateTable& estimates, const StateTable& truth,
                         Evaluation* evaluation);

}  // namespace fgs

#endif  // FGS_PROBLEMS_METRICS_H_
