// Truths and estimates: CSV with a header `t,x1..xn` in the state's order,
// estimates followed by the covariance's upper triangle `P11,P12,...,Pnn`.
// A truth may name a subset of the columns (e.g. t,x1,x2,x4); the rest are
// unknown (NaN here).

#ifndef FGS_PROBLEMS_TRAJECTORY_H_
#define FGS_PROBLEMS_TRAJECTORY_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "problems/status.h"

namespace fgs {

struct StateTable {
  std::string path;
  int dim = 0;               // the state dimension n
  std::vector<int> columns;  // state components given (0-based), file order
  bool has_cov = false;
  std::vector<double> t;
  std::vector<Eigen::VectorXd> x;  // n values, NaN where not given
  std::vector<Eigen::MatrixXd> P;  // n x n, when has_cov
  std::vector<int> lines;

  bool Has(int component) const;
};

// Reads a truth or estimate table. state_dim is the dimension the columns
// must fit, or -1 to take it from the header (the largest x index, or the
// covariance's size when P columns are present). Rows must be in strictly
// increasing time.
Status ReadStateTable(const std::string& path, int state_dim,
                      StateTable* table);

// The covariance's upper-triangle header names P11,P12,...,Pnn.
std::vector<std::string> CovarianceColumnNames(int n);

// Writes estimates with covariances, atomically.
Status WriteEstimates(const std::string& path, const std::vector<double>& t,
                      const std::vector<Eigen::VectorXd>& x,
                      const std::vector<Eigen::MatrixXd>& P);

// A bias or scale estimate: `t,sensor,s1[,s2...]` and its covariance.
struct ParameterEstimate {
  double t = 0.0;
  std::string sensor;  // "name" for a bias, "name:scale" for a scale
  Eigen::VectorXd value;
  Eigen::MatrixXd cov;
};

// Writes bias and scale estimates, atomically. Rows of smaller dimension
// than the widest leave the extra columns empty. Without any covariance (all
// cov empty, a simulation's true values; rows not empty) the file has no
// P columns.
Status WriteParameterEstimates(const std::string& path,
                               const std::vector<ParameterEstimate>& rows);

}  // namespace fgs

#endif  // FGS_PROBLEMS_TRAJECTORY_H_
