// The reference linear Kalman filter and Rauch-Tung-Striebel smoother for cv
// states seen by gnss_position sensors (no bias, no scale): the oracle the
// factor graph is checked against. Independent of the factor code: it uses
// the textbook F, Q and H = [I 0] directly.
//
//   predict:  x- = F x,  P- = F P F^T + Q
//   update:   S = H P- H^T + R,  K = P- H^T S^-1,  x = x- + K (y - H x-),
//             P = (I - K H) P- (I - K H)^T + K R K^T      (Joseph form)
//   smooth:   G_k = P_k F^T (P-_{k+1})^-1,
//             xs_k = x_k + G_k (xs_{k+1} - x-_{k+1}),
//             Ps_k = P_k + G_k (Ps_{k+1} - P-_{k+1}) G_k^T
//
// Rows at equal times update the same state, one after another. It lives
// with the tests: only they and the benchmarks use it.

#ifndef FGS_TESTS_KALMAN_RTS_H_
#define FGS_TESTS_KALMAN_RTS_H_

#include <vector>

#include "Eigen/Core"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/status.h"

namespace fgs {

struct KalmanResult {
  std::vector<double> t;  // the prior's time and every distinct row time
  std::vector<Eigen::Vector4d> filtered_x, smoothed_x;
  std::vector<Eigen::Matrix4d> filtered_P, smoothed_P;
};

// Fails if the setup is not cv with only unbiased gnss_position sensors.
Status RunKalmanRts(const Setup& setup, const std::vector<Measurement>& rows,
                    KalmanResult* result);

}  // namespace fgs

#endif  // FGS_TESTS_KALMAN_RTS_H_
