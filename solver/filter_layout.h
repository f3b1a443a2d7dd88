// The vector the initial-guess filter (initializer.h) carries, and the
// evaluation of a row over it:
//
//   s = [x, random-walk biases, constant-bias corrections, clones]
//
// x is the state at the current time. A random-walk bias is a state: its
// current value is estimated and stepped by Q dt between its blocks. A clone
// is a copy of the state at an integrated sensor's previous row (stochastic
// cloning), so that the two ends of its interval keep their correlation.
//
// The constant biases and scales are the calibration: the filter holds them
// at their values (their priors' means), and the batch solve releases them
// from the filter's trajectory. Estimating a scale in a first pass over a
// log lets it absorb the start's errors (1 + k near 0 seen); carrying its
// prior uncertainty instead (a Schmidt "consider" filter) makes a sensor
// with a wide scale prior all but useless to the filter, which then drifts
// off (a range whose scale is known to 20 % says little at 40 m). Scales,
// and biases without a prior, are therefore held as if known.
//
// An estimated constant bias with a prior, though, is carried: s holds a
// correction d to its value (the row sees value + d), d ~ N(0, prior cov),
// never stepped and never written back. Held as if known, a bias several of
// its prior's standard deviations off its mean (a gnss offset of 5 m with a
// 1.5 m noise) would make the filter trust the biased sensor fully, pull
// the trajectory by the offset, and its chi-square gate (core/gate.h),
// whose innovation covariance then leaves the bias's uncertainty out, gate
// the sensor's good rows.

#ifndef FGS_SOLVER_FILTER_LAYOUT_H_
#define FGS_SOLVER_FILTER_LAYOUT_H_

#include <vector>

#include "Eigen/Core"
#include "problems/factor_graph.h"

namespace fgs {

class FilterLayout {
 public:
  explicit FilterLayout(FactorGraph* graph);

  struct Walk {
    int sensor = -1;
    int offset = 0;  // in s
    int size = 0;
    Eigen::MatrixXd q;      // Q per second
    int block_index = 0;    // the sensor's current bias block
    Eigen::MatrixXd prior;  // of the first block
  };

  int n() const { return n_; }
  int s_dim() const { return s_dim_; }  // [x, walks, clones]
  // [x, walks, corrections]: what is smoothed
  int dyn_dim() const { return dyn_dim_; }
  int dim() const { return s_dim_; }
  const std::vector<Walk>& walks() const { return walks_; }
  std::vector<Walk>& walks() { return walks_; }
  int walk_of(int sensor) const { return walk_of_[sensor]; }
  // The offset in s of the sensor's constant-bias correction, or -1.
  int correction_of(int sensor) const { return correction_of_[sensor]; }
  int clone_of(int sensor) const { return clone_of_[sensor]; }  // -1: none

  // The whitened residual (m values) of a row at s (the constant biases and
  // scales at their values), and its Jacobian over s (m x dim(),
  // overwritten). False if it cannot be evaluated or is not finite.
  bool EvaluateRow(const MeasurementEntry& e, const Eigen::VectorXd& s,
                   double* r, Eigen::Ref<Eigen::MatrixXd> J) const;
  // The residual only.
  bool EvaluateRow(const MeasurementEntry& e, const Eigen::VectorXd& s,
                   double* r) const;

  // The initial covariance of s: the state prior, each walk's prior (a flat
  // 1e8 without one), each correction's bias prior; every clone a copy of
  // x_0.
  Eigen::MatrixXd InitialCovariance() const;

 private:
  bool Evaluate(const MeasurementEntry& e, const Eigen::VectorXd& s, double* r,
                Eigen::Ref<Eigen::MatrixXd>* J) const;

  FactorGraph* graph_;
  int n_ = 0, s_dim_ = 0, dyn_dim_ = 0;
  std::vector<Walk> walks_;
  std::vector<int> walk_of_;   // by sensor: index into walks_, or -1
  std::vector<int> clone_of_;  // by sensor: offset in s, or -1
  // Constant-bias corrections: by sensor, the offset in s (or -1), and the
  // bias prior's covariance.
  std::vector<int> correction_of_;
  std::vector<Eigen::MatrixXd> correction_prior_;
  // Scratch of Evaluate: each block's Jacobian, kept so that an evaluation
  // allocates nothing once the sizes have been seen.
  using RowMajor =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  mutable RowMajor jac_[4];
};

// A stand-in for a parameter without a prior: the filter needs a finite
// covariance, and this one says "unknown" on any scale fgs meets. It is
// used only for the initial guess; the smoother itself has no such prior.
constexpr double kFlatVariance = 1e8;

}  // namespace fgs

#endif  // FGS_SOLVER_FILTER_LAYOUT_H_
