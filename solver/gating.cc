#include "solver/gating.h"

#include <cmath>
#include <limits>

#include "Eigen/Cholesky"
#include "problems/metrics.h"

namespace fgs {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// NIS = r^T S^-1 r for S symmetric positive definite (S >= I here).
GateTest Finish(const Eigen::Ref<const Eigen::VectorXd>& r,
                const Eigen::MatrixXd& S, double threshold) {
  GateTest test;
  test.threshold = threshold;
  test.nis = kInfinity;
  if (r.allFinite() && S.allFinite()) {
    const Eigen::LLT<Eigen::MatrixXd> llt(S);
    if (llt.info() == Eigen::Success) {
      test.nis = llt.matrixL().solve(r).squaredNorm();
    }
  }
  // A NaN NIS fails: a row that cannot be evaluated is not plausible.
  test.passed = test.nis <= threshold;
  return test;
}

}  // namespace

double GateThreshold(double probability, int dof) {
  if (!(probability > 0.0) || dof <= 0) return kInfinity;
  return ChiSquareQuantile(probability, dof);
}

GateTest TestGate(const Eigen::Ref<const Eigen::VectorXd>& r,
                  const Eigen::Ref<const Eigen::MatrixXd>& J,
                  const Eigen::Ref<const Eigen::MatrixXd>& P,
                  double threshold) {
  Eigen::MatrixXd S = J * P * J.transpose();
  S.diagonal().array() += 1.0;
  return Finish(r, S, threshold);
}

GateTest TestGateSqrtInformation(const Eigen::Ref<const Eigen::VectorXd>& r,
                                 const Eigen::Ref<const Eigen::MatrixXd>& J,
                                 const Eigen::Ref<const Eigen::MatrixXd>& U,
                                 double threshold) {
  // W = U^-T J^T: solve U^T W = J^T.
  const Eigen::MatrixXd W =
      U.triangularView<Eigen::Upper>().transpose().solve(J.transpose());
  Eigen::MatrixXd S = W.transpose() * W;
  S.diagonal().array() += 1.0;
  return Finish(r, S, threshold);
}

void RemoveGatedMeasurements(const std::vector<GatedMeasurement>& gated,
                             FactorGraph* graph) {
  if (gated.empty()) return;
  std::vector<bool> remove(graph->measurements.size(), false);
  for (const GatedMeasurement& g : gated) {
    if (remove[g.measurement]) continue;
    remove[g.measurement] = true;
    graph->problem->RemoveResidualBlock(graph->measurements[g.measurement].id);
  }
  size_t kept = 0;
  for (size_t i = 0; i < graph->measurements.size(); ++i) {
    if (remove[i]) continue;
    if (kept != i)
      graph->measurements[kept] = std::move(graph->measurements[i]);
    ++kept;
  }
  graph->measurements.resize(kept);
}

}  // namespace fgs
