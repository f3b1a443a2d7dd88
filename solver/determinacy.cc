#include "solver/determinacy.h"

#include <cmath>
#include <string>

#include "problems/output_file.h"
#include "solver/core/block_qr.h"

namespace fgs {
namespace {

// The square-root weight of the first state's prior in the test: its
// information times 1e-8, its standard deviations times 1e4.
constexpr double kPriorWeight = 1e-4;

}  // namespace

Status CheckDeterminedByData(const LeastSquares& problem,
                             const Ordering& ordering,
                             const std::vector<Eigen::MatrixXd>& covs) {
  // The parameters to test: estimated constants without a prior.
  std::vector<bool> has_prior(problem.num_parameter_blocks(), false);
  std::vector<double> weights(problem.num_residual_blocks(), 1.0);
  for (int i = 0; i < problem.num_residual_blocks(); ++i) {
    const ResidualBlock& r = problem.residual(i);
    if (r.kind == ResidualKind::kParameterPrior) {
      has_prior[problem.blocks(i)[0]] = true;
    } else if (r.kind == ResidualKind::kStatePrior) {
      weights[i] = kPriorWeight;
    }
  }
  std::vector<int> tested;
  for (int j = 0; j < ordering.num_blocks(); ++j) {
    const ParameterBlock& b = problem.parameter(ordering.block(j));
    if ((b.kind == BlockKind::kBias || b.kind == BlockKind::kScale) &&
        !has_prior[ordering.block(j)]) {
      tested.push_back(j);
    }
  }
  if (tested.empty()) return Status::Ok();

  BlockQr qr(ordering.sizes());
  double cost = 0.0;
  const EvaluationFault f = Linearize(problem, ordering, &qr, &cost, &weights);
  if (f.failed()) return problem.Fault(f.residual, f.what);
  int bad = -1, component = 0;
  if (!qr.Factorize(nullptr, &bad, &component)) {
    return Status::Error("without the prior of the first state, " +
                         problem.Label(ordering.block(bad)) +
                         " is not determined (component " +
                         std::to_string(component + 1) + ")");
  }
  std::vector<Eigen::MatrixXd> weak;
  qr.MarginalCovariances(&weak);
  for (int j : tested) {
    const ParameterBlock& b = problem.parameter(ordering.block(j));
    for (int c = 0; c < ordering.sizes()[j]; ++c) {
      const double ratio = std::sqrt(weak[j](c, c) / covs[j](c, c));
      if (ratio <= kFollowsPriorRatio) continue;  // a NaN is reported too
      return Status::Error(
          problem.Label(ordering.block(j)) +
          " is not determined by the data: it is pinned only by the prior "
          "of the first state (with that prior 1e4 times wider, its standard "
          "deviation" +
          (b.size > 1 ? " (component " + std::to_string(c + 1) + ")"
                      : std::string()) +
          " grows " + FormatDouble(std::round(ratio)) +
          "-fold); give it a prior (prior_std) or a sensor that observes it");
    }
  }
  return Status::Ok();
}

}  // namespace fgs
