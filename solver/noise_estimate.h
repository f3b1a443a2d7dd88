// --estimate_noise (calibrator.h): each sensor's R re-estimated from its
// residuals at the solution, with a degrees-of-freedom correction.
//
// A row's whitened residual r_i = L e_i has, in a linear-Gaussian model,
// E[r_i r_i^T] = I - H_i with H_i = J_i Sigma J_i^T its leverage (whitened
// Jacobian J_i, posterior covariance Sigma): the estimate has used up that
// part of the row. With W = mean r r^T and H = mean H_i over the sensor's N
// rows,
//
//   R_new = L^-1 (I - H)^-1/2 W (I - H)^-1/2 L^-T        (L^T L = R),
//   d = 1: R_new = (sum e_i^2 - sum B_i (1 - h_i)) / (N - p),
//
// B_i the motion model's share of an integrated row's variance (distance:
// q dt^3 / 12), p = sum trace(H_i) the sensor's share of the effective
// number of parameters. Its fixed point R_new = R is that of expectation-
// maximisation (the maximum-likelihood R), reached in far fewer rounds.

#ifndef FGS_SOLVER_NOISE_ESTIMATE_H_
#define FGS_SOLVER_NOISE_ESTIMATE_H_

#include <vector>

#include "problems/factor_graph.h"
#include "problems/setup.h"
#include "problems/status.h"
#include "solver/calibrator.h"
#include "solver/core/block_qr.h"
#include "solver/core/linearizer.h"

namespace fgs {

// qr: the factorisation at the solution over `ordering`, with
// MarginalCovariances() called. One estimate per setup sensor.
Status EstimateNoise(const Setup& setup,
                     const std::vector<const FactorGraph*>& graphs,
                     const Ordering& ordering, const BlockQr& qr,
                     std::vector<NoiseEstimate>* noise);

}  // namespace fgs

#endif  // FGS_SOLVER_NOISE_ESTIMATE_H_
