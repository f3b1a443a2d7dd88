// How well a solution fits its model, after every solve.
//
// Per sensor, and for the motion model and the priors, the normalised cost
//
//   chi2 / dof,   chi2 = 2 cost = sum |r|^2 over the group's residuals,
//                 dof  = m - p,  p = sum_i trace(J_i Sigma J_i^T),
//
// m the group's residual count and p its share of the estimated parameters
// (the leverage of its rows: J_i a row's whitened Jacobian, Sigma the
// posterior covariance). If the noise is right chi2 ~ chi-square(dof), so
// the ratio is about 1; the report gives its 99.9 % range and flags a group
// outside it, and warns by name when a group is also off by more than a
// factor kFarFactor (the model, or its noise, does not fit the data). Rows
// with a robust loss are summed without it (the loss's scale, not the
// chi-square, governs them) and their group is not judged.
//
// And every constant bias or scale whose estimate lies more than
// kMisfitSigmas of its prior's standard deviation from the prior's mean is
// named: the data pull it where its prior says it almost cannot be, which
// is a misfit of the model, not a calibration.

#ifndef FGS_SOLVER_CORE_FIT_REPORT_H_
#define FGS_SOLVER_CORE_FIT_REPORT_H_

#include <string>
#include <vector>

#include "problems/least_squares.h"
#include "solver/core/block_qr.h"
#include "solver/core/linearizer.h"

namespace fgs {

constexpr double kFarFactor = 3.0;
constexpr double kMisfitSigmas = 5.0;

struct FitGroup {
  std::string name;       // a sensor's name, "motion", "priors"
  int residuals = 0;      // m
  double chi2 = 0.0;      // without robust losses
  double leverage = 0.0;  // p
  bool robust = false;    // some rows have a robust loss: not judged
  double dof() const { return residuals - leverage; }
  double normalized() const { return dof() > 0.0 ? chi2 / dof() : 0.0; }
  double low = 0.0, high = 0.0;  // the 99.9 % range of normalized()
  bool outside = false;
  bool far = false;  // outside, and off by more than kFarFactor
};

struct ParameterMisfit {
  std::string name;  // "scale wheel", "bias gnss (component 2)"
  double sigmas = 0.0;
};

struct FitReport {
  std::vector<FitGroup> groups;
  std::vector<ParameterMisfit> misfits;
  // The lines to print (one per group), and one warning per far group and
  // misfit.
  std::vector<std::string> Lines() const;
  std::vector<std::string> Warnings() const;
};

// qr: the factorisation at the solution over `ordering`, with
// MarginalCovariances() called (for the leverage); null: leverage 0.
FitReport MakeFitReport(const LeastSquares& problem, const Ordering& ordering,
                        const BlockQr* qr);

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_FIT_REPORT_H_
