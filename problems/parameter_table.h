// Reading the bias and scale files: what fgs_smooth --biases_out and
// fgs_window write (with covariance columns) and what fgs_simulate
// --truth_biases writes (without), and scoring estimates against a truth.

#ifndef FGS_PROBLEMS_PARAMETER_TABLE_H_
#define FGS_PROBLEMS_PARAMETER_TABLE_H_

#include <string>
#include <vector>

#include "problems/status.h"
#include "problems/trajectory.h"

namespace fgs {

// Reads `t,sensor,s1..sm[,P11..Pmm]`. A row of a parameter of dimension
// d < m leaves its later value and covariance fields empty. Without P
// columns every cov is empty. Errors name the file and line.
Status ReadParameterTable(const std::string& path,
                          std::vector<ParameterEstimate>* rows, bool* has_cov);

// One parameter ("gnss", "wheel:scale") of estimates against its truth,
// matched row by row at equal times (within time_tolerance).
struct ParameterScore {
  std::string name;
  int dim = 0;
  int matched = 0;        // estimate rows with a truth row
  int without_truth = 0;  // estimate rows without one
  // Constant (one matched row): its error and z = error / std per
  // component. A random walk (several rows): the RMSE per component, and
  // the mean NEES over its rows (dim dof each).
  std::vector<double> error, z, rmse;
  double nees = 0.0;
};

// Every estimated parameter, in the estimates' order. Truth parameters
// without estimates are counted in *truth_only. Fails when the estimates
// have no covariance or nothing matches.
Status ScoreParameters(const std::vector<ParameterEstimate>& estimates,
                       const std::vector<ParameterEstimate>& truth,
                       double time_tolerance,
                       std::vector<ParameterScore>* scores, int* truth_only);

// The report lines, one per parameter.
std::string FormatParameterScores(const std::vector<ParameterScore>& scores,
                                  int truth_only);

}  // namespace fgs

#endif  // FGS_PROBLEMS_PARAMETER_TABLE_H_
