// Accuracy and consistency of estimates against a truth: position and
// velocity RMSE, and the normalised estimation error squared (NEES)
//   e_k = wrap(x_hat_k - x_k),  q_k = e_k^T P_k^-1 e_k
// over the d components the truth gives, at the N truth rows that have an
// estimate. With honest covariances each q_k is chi2(d), but the q_k of a
// smoother are correlated in time, so the N rows are not N independent
// samples: the mean NEES is judged against the chi-square interval of the
// mean of n_eff independent chi2(d) values,
//   [chi2_{0.025}(n_eff d), chi2_{0.975}(n_eff d)] / n_eff,
// where n_eff = N / tau is the effective sample size of the series q_k and
// tau its integrated autocorrelation time (Geyer's initial monotone
// sequence estimator). docs/formats.md, "Evaluation".

#ifndef FGS_PROBLEMS_METRICS_H_
#define FGS_PROBLEMS_METRICS_H_

#include <string>
#include <vector>

#include "Eigen/Core"
#include "problems/setup.h"
#include "problems/status.h"
#include "problems/trajectory.h"

namespace fgs {

// The p-quantile of the chi-square distribution with k degrees of freedom.
double ChiSquareQuantile(double p, double k);

// e^T P^-1 e over the components in `components` (angles per `is_angle`).
double Nees(const Eigen::VectorXd& error, const Eigen::MatrixXd& P,
            const std::vector<int>& components);

// The effective sample size n_eff = N / tau of a stationary series of N
// values, tau = 1 + 2 sum_{k>=1} rho_k its integrated autocorrelation time,
// estimated with Geyer's initial monotone sequence: with the sample
// autocovariances gamma_k (divisor N) and the pair sums
// G_m = gamma_{2m} + gamma_{2m+1}, the sum runs over the initial G_m that
// are positive, each G_m capped at its predecessor, and
//   tau = (-gamma_0 + 2 sum_m G_m) / gamma_0.
// Clamped to [1, N] (an anti-correlated series counts as independent); N
// for a constant series, 0 for an empty one.
double EffectiveSampleSize(const std::vector<double>& series);

// The interval [low, high] holding the mean of n independent chi2(dof)
// values with probability `confidence` (central): the quantiles of
// chi2(n dof) / n. n need not be an integer. Exact (the regularised
// incomplete gamma function) for n dof <= 1e4, the Wilson-Hilferty
// approximation chi2_p(k) = k (1 - 2/(9k) + z_p sqrt(2/(9k)))^3 above
// (relative error below 1e-6 there).
void MeanChiSquareInterval(double n, double dof, double confidence, double* low,
                           double* high);

struct EvaluateOptions {
  // A truth row and an estimate match when their times differ by at most
  // this (seconds); the nearest estimate is taken. Distinct log times are at
  // least 1e-9 s apart (docs/errors.md), so the default cannot confuse two
  // states.
  double time_tolerance = 1e-9;
};

struct Evaluation {
  int rows = 0;                     // truth rows matched by an estimate
  int truth_without_estimate = 0;   // truth rows with no estimate near
  int estimates_without_truth = 0;  // estimate rows no truth row matched
  double position_rmse = 0;         // sqrt(mean |p_hat - p|^2)
  bool has_velocity = false;
  double velocity_rmse = 0;  // cv: [v1 v2]; ct: v [cos phi, sin phi]
  bool has_heading = false;
  double heading_rmse = 0;  // ct, wrapped
  // With covariances in the estimates:
  bool has_nees = false;
  int nees_dof = 0;  // components per row
  double nees_mean = 0;
  std::vector<double> nees;            // per matched truth row, in time order
  double nees_effective_rows = 0;      // EffectiveSampleSize(nees)
  double nees_low = 0, nees_high = 0;  // MeanChiSquareInterval, 95 %
  bool nees_inside() const {
    return nees_mean >= nees_low && nees_mean <= nees_high;
  }
};

// Checks that a truth or estimates table has the state of the setup's model:
// the estimates must have its dimension; a truth must not be the whole state
// of another model (a cv truth t,x1..x4 against a ct setup).
Status CheckStateTableAgainstSetup(const StateTable& table, bool is_truth,
                                   const Setup& setup);

// Matches truth rows to estimate rows at the same time (to
// options.time_tolerance). The state model (velocity and angle conventions)
// is the one of the estimates' dimension (5: ct). Errors, naming the truth:
// a truth whose columns do not fit the estimates (more state columns, or
// exactly the whole state of another model: a cv truth t,x1..x4 against ct
// estimates), a truth without x1 and x2, and no truth row with an estimate.
Status EvaluateEstimates(const StateTable& estimates, const StateTable& truth,
                         const EvaluateOptions& options,
                         Evaluation* evaluation);
Status EvaluateEstimates(const StateTable& estimates, const StateTable& truth,
                         Evaluation* evaluation);

// The report fgs_evaluate prints, one quantity a line:
//   rows N (matched within T s; truth rows without estimate A, estimates
//     without truth B)
//   position_rmse ..., velocity_rmse ..., heading_rmse ... (what the truth
//     gives)
//   nees M (d dof per row; effective sample size E of N rows; 95% interval
//     of the mean for E independent samples [L, H]: inside|outside)
std::string FormatEvaluation(const Evaluation& evaluation,
                             const EvaluateOptions& options);

}  // namespace fgs

#endif  // FGS_PROBLEMS_METRICS_H_
