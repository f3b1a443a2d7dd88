// Chi-square gating of a measurement row against a prediction (setup key
// `gate: p` per sensor).
//
// A row's whitened residual r = L (y - h(z) - s) (m values) at the predicted
// variables z, whose covariance is P, with J = dr/dz (m x d), has the
// innovation covariance and the normalised innovation squared
//
//   S = J P J^T + I,    NIS = r^T S^-1 r,
//
// (the I is the whitened measurement noise). If the row is consistent with
// the prediction, NIS ~ chi2(m); the row passes the gate p when
//
//   NIS <= ChiSquareQuantile(p, m),
//
// so a consistent row is gated with probability 1 - p. z is whatever the row
// depends on: the state (and, for an integrated sensor, the state at its
// interval's start), and the estimated bias and scale blocks; P must be their
// joint covariance (leaving out a correlation or an uncertain bias makes S
// too small and gates good rows).
//
// The batch smoother gates in its initial-guess filter (solver/initializer.h)
// and removes the gated rows before the solve (RemoveGatedMeasurements); the
// sliding window gates a row against its window's prediction before adding
// its factor. Both count and report the gated rows.

#ifndef FGS_SOLVER_GATING_H_
#define FGS_SOLVER_GATING_H_

#include <vector>

#include "Eigen/Core"
#include "ceres/cost_function.h"
#include "problems/factor_graph.h"

namespace fgs {

// The gate's threshold ChiSquareQuantile(probability, dof); +infinity (every
// row passes) when probability <= 0, i.e. the sensor has no gate.
double GateThreshold(double probability, int dof);

struct GateTest {
  double nis = 0.0;        // r^T S^-1 r (+infinity if r or S is not finite)
  double threshold = 0.0;  // GateThreshold(probability, m)
  bool passed = true;      // nis <= threshold
};

// The test in covariance form: P is d x d, the covariance of the variables J
// differentiates by. threshold: GateThreshold(p, r.size()) (computed once per
// sensor by the caller, it is a root search).
GateTest TestGate(const Eigen::Ref<const Eigen::VectorXd>& r,
                  const Eigen::Ref<const Eigen::MatrixXd>& J,
                  const Eigen::Ref<const Eigen::MatrixXd>& P, double threshold);

// The same in square-root information form, as a QR factorisation holds it:
// U is d x d upper triangular with U^T U = P^-1 (the information of the
// marginal of those variables, e.g. the trailing block of a factorisation
// that eliminated everything else first). Then J P J^T = W^T W with
// W = U^-T J^T, one triangular solve, no inverse.
GateTest TestGateSqrtInformation(const Eigen::Ref<const Eigen::VectorXd>& r,
                                 const Eigen::Ref<const Eigen::MatrixXd>& J,
                                 const Eigen::Ref<const Eigen::MatrixXd>& U,
                                 double threshold);

// The test of a row against a motion prediction, for a filter or window
// that holds an estimate x_a at an earlier time (the sliding window's newest
// state) and the row arrives at a later time t:
//   x_t = the motion model's mean from x_a (motion residual r(x_a, x_t) = 0,
//         by Newton's method), F = dx_t/dx_a = -B^-1 A, Q = B^-1 B^-T
//         (A, B: the whitened motion residual's Jacobians);
//   the row's cost over `blocks` (as passed to it: [state] or, integrated,
//   [interval start, state], then bias, scale); blocks[predicted] is x_t
//   (its pointer is ignored), the others are given at their values;
//   z = [x_a, the blocks with is_free[i] (not the predicted one), in order],
//   P its joint covariance (n + their sizes, square);
//   J_z = [J_t F, J_free...],  S = J_z P J_z^T + J_t Q J_t^T + I.
// motion == nullptr: t is x_a's own time (x_t = x_a, F = I, Q = 0).
// *x_predicted (if given) receives x_t. A row or motion that cannot be
// evaluated fails the gate (nis = +infinity).
GateTest TestGateAfterMotion(const ceres::CostFunction* motion,
                             const double* x_a, int n,
                             const ceres::CostFunction& row,
                             const std::vector<const double*>& blocks,
                             int predicted, const std::vector<bool>& is_free,
                             const Eigen::Ref<const Eigen::MatrixXd>& P,
                             double threshold,
                             std::vector<double>* x_predicted = nullptr);

// A row the batch smoother's filter gated.
struct GatedMeasurement {
  int measurement = 0;  // index into FactorGraph::measurements
  double nis = 0.0;
  double threshold = 0.0;
};

// Removes the gated rows' residual blocks from the graph's problem, and their
// entries from graph->measurements (so that every entry left is in the
// problem). The blocks the rows touched stay. Fast only on a problem made
// with Problem::Options::enable_fast_removal (BuildFactorGraph makes its own
// problem so when some sensor has a gate); otherwise each removal scans the
// problem.
void RemoveGatedMeasurements(const std::vector<GatedMeasurement>& gated,
                             FactorGraph* graph);

}  // namespace fgs

#endif  // FGS_SOLVER_GATING_H_
