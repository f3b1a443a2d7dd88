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
// The batch smoother and the calibrator gate in the initial-guess filter
// (solver/initializer.h) and leave the gated rows out of the solve; the
// sliding window gates a row against its window's prediction before adding
// its factor. All three record them as GatedRows.

#ifndef FGS_SOLVER_CORE_GATE_H_
#define FGS_SOLVER_CORE_GATE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "ceres/cost_function.h"
#include "factors/motion_registry.h"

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
// that holds an estimate x_a at an earlier time and the row arrives at a
// later time (x_t: motion_prediction.h, with F and Q):
//   the row's cost over `blocks` (as passed to it: [state] or, integrated,
//   [interval start, state], then bias, scale); blocks[predicted] is x_t
//   (its pointer is ignored), the others are given at their values;
//   z = [x_a, the blocks with is_free[i] (not the predicted one), in order],
//   P its joint covariance (n + their sizes, square);
//   J_z = [J_t F, J_free...],  S = J_z P J_z^T + J_t Q J_t^T + I.
// motion == nullptr: the row is at x_a's own time (x_t = x_a, F = I, Q = 0).
// A row or motion that cannot be evaluated fails the gate (nis = +infinity).
GateTest TestGateAfterMotion(ceres::CostFunction* motion,
                             const MotionModelInfo& model, double dt,
                             const double* x_a, const ceres::CostFunction& row,
                             const std::vector<const double*>& blocks,
                             int predicted, const std::vector<bool>& is_free,
                             const Eigen::Ref<const Eigen::MatrixXd>& P,
                             double threshold);

// A row a gate rejected.
struct GatedRow {
  int source = 0;  // the log (the calibrator's index)
  int row = 0;     // index into the log's sorted rows
  int line = 0;    // line in the log file
  int sensor = 0;  // index into Setup::sensors
  double nis = 0.0;
  double threshold = 0.0;
};

// The rows the gates rejected in a run: counted per sensor, and the first
// `keep` of each sensor kept (every one with keep < 0).
class GatedRows {
 public:
  explicit GatedRows(int num_sensors = 0, int keep = -1)
      : count_(num_sensors, 0), keep_(keep) {}
  void Add(const GatedRow& row);
  int64_t count(int sensor) const { return count_[sensor]; }
  int64_t total() const;
  const std::vector<int64_t>& per_sensor() const { return count_; }
  // The rows kept, in the order they came.
  const std::vector<GatedRow>& rows() const { return rows_; }
  void SortByRow();
  // One line per sensor with gated rows, "gated 3 rows of sensor radar
  // (lines 12, 40, 97)", at most ten lines each (sources: the logs' names,
  // named when there are several).
  std::vector<std::string> Describe(
      const std::vector<std::string>& sensor_names,
      const std::vector<std::string>& sources = {}) const;

 private:
  std::vector<int64_t> count_;
  std::vector<GatedRow> rows_;
  int keep_;
};

}  // namespace fgs

#endif  // FGS_SOLVER_CORE_GATE_H_
