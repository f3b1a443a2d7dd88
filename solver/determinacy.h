// Is every estimated parameter determined by the data?
//
// The covariance step (BlockQr::Factorize) already fails, naming the block,
// when the information is singular. But a graph always has the prior of its
// first state, and that prior alone can pin a parameter the data do not
// determine: a gnss bias with no prior of its own, gnss being the only
// position sensor, is then "estimated" as the gnss rows minus the prior's
// position, with the prior's spread. The answer is finite, but it says
// nothing about the sensor.
//
// The test: linearise at the estimate once more with the first state's prior
// weakened to 1e-8 of its information (its standard deviations 1e4 times
// wider). A parameter the data determine keeps its standard deviation within
// the ratio of its data-only to its posterior spread; one that follows the
// state prior grows with it, 1e4-fold. A standard deviation that grows by
// more than kFollowsPriorRatio = 100 is reported. Only constant biases and
// scales that are estimated and have no prior of their own are tested (a
// prior, or a calibrated value, is the user's statement that the data need
// not determine it); random walks and states are not (a state may be
// determined by its prior and the motion alone: dead reckoning).
//
// It costs one more linearisation and selected inverse, and runs only when
// the setup has such a parameter.

#ifndef FGS_SOLVER_DETERMINACY_H_
#define FGS_SOLVER_DETERMINACY_H_

#include <vector>

#include "problems/factor_graph.h"
#include "problems/setup.h"
#include "problems/status.h"

namespace fgs {

constexpr double kFollowsPriorRatio = 100.0;

// blocks: FactorGraph::OrderedBlocks(); covs: their marginal covariances at
// the graph's current point (PolishAndComputeCovariances). An error naming
// the first parameter ("bias gnss", "scale wheel") whose spread follows the
// state prior.
Status CheckDeterminedByData(const Setup& setup,
                             const std::vector<FactorGraph::Block>& blocks,
                             const std::vector<Eigen::MatrixXd>& covs,
                             FactorGraph* graph);

}  // namespace fgs

#endif  // FGS_SOLVER_DETERMINACY_H_
