// The marginal likelihood of a sensor's scale.
//
// A scaled row's whitened residual is r = L (y - (1 + k) h(x) - b), so its
// Jacobian in the states, J_x, is proportional to 1 + k, and the states'
// information H_xx(k) grows as (1 + k)^2 in the rows' part. The joint
// maximum over the states and k is then biased toward a larger k (a
// Neyman-Scott effect: a larger scale shrinks the velocity fluctuations
// the rows resolve, and with them the motion prior's cost; docs/solver.md,
// "Scales", gives the Monte Carlo). The states' marginal likelihood
// (Laplace) adds
//
//   (1/2) log det H_xx(k),   d/dk = (1/(1 + k)) sum_rows tr(J_x H_xx^-1 J_x^T)
//                                 = L_s / (1 + k),
//
// L_s the rows' leverage on the states given the calibration (H_xx^-1 the
// states' covariance conditional on the biases and scales:
//   P_xx - P_xt P_tt^-1 P_tx
// from the marginal blocks, t the constant bias and scale blocks). With L_s
// held, the term is L_s log(1 + k), kept as the residual
//
//   r(k) = sqrt(2 (L_s log(1 + k) + C)),   C = 10 L_s,
//
// (r r' = L_s / (1 + k), the term's gradient), and L_s is re-evaluated at
// each solution until it settles (solve_stages.h).
//
// The Laplace form is exact only where h is linear in the states. A speed
// |v| is not: its mean over the states' spread exceeds |v^| by about
// sigma_perp^2 / (2 |v^|) (sigma_perp across the track), and the joint fit
// of (1 + k) |v^| to the rows then leaves k high by that share. So each
// scaled row's residual is also held, with L_s, at its mean over the
// states' spread given the calibration, by the sigma points x +- s_j of
// that covariance (S S^T = P_xx - P_xt P_tt^-1 P_tx on the row's states):
//
//   r~(x) = r(x) + (1/2) sum_j (r(x^ + s_j) + r(x^ - s_j) - 2 r(x^)),
//
// the correction taken at the solution x^ and added as a constant
// (LeastSquares::SetMeanCorrection), until the next re-evaluation. What
// the log det and the correction each remove of the bias, over fleets of
// cv logs, is in docs/solver.md ("Scales").

#ifndef FGS_SOLVER_SCALE_LOG_DET_H_
#define FGS_SOLVER_SCALE_LOG_DET_H_

#include <utility>
#include <vector>

#include "problems/least_squares.h"
#include "solver/core/block_qr.h"
#include "solver/core/linearizer.h"

namespace fgs {

// The estimated scale blocks among `blocks`, their L_s, and the scaled
// rows' mean corrections, at the solution the factorisation (with
// MarginalCovariances done) was made at.
struct ScaleLeverage {
  std::vector<int> scale_blocks;  // problem block indices
  std::vector<double> leverage;   // L_s, same order
  // Each scaled row's posterior-mean correction: residual index and value.
  std::vector<std::pair<int, std::vector<double>>> corrections;
};
ScaleLeverage ComputeScaleLeverage(const LeastSquares& problem,
                                   const Ordering& ordering, const BlockQr& qr);

// Adds the term of each scale (kScaleLogDet residuals, one per block), or
// sets the leverage of those already added; activates them; and holds the
// scaled rows at their mean corrections.
void SetScaleLogDets(const ScaleLeverage& leverage, LeastSquares* problem);

// Deactivates them, and keeps the rows' mean corrections: the reported
// cost and the fit report judge the rows as the estimator fits them (a
// scaled row's residual about its mean over the states' spread). Without
// the corrections a row group that carries most of the states' leverage
// reads far outside its chi-square range though it fits.
void DeactivateScaleLogDets(LeastSquares* problem);

}  // namespace fgs

#endif  // FGS_SOLVER_SCALE_LOG_DET_H_
