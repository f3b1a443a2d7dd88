// Is every estimated parameter determined by the data?
//
// A graph always has the prior of its first state, and that prior alone can
// pin a parameter the data do not determine: a gnss bias with no prior of
// its own, gnss being the only position sensor, is then "estimated" as the
// gnss rows minus the prior's position, with the prior's spread. The answer
// is finite, but it says nothing about the sensor.
//
// The test: linearise at the estimate once more with each first-state
// prior weakened to 1e-8 of its information (its standard deviations 1e4
// times wider). A parameter the data determine keeps its standard deviation
// within the ratio of its data-only to its posterior spread; one that
// follows the state prior grows with it, 1e4-fold. A standard deviation
// that grows by more than kFollowsPriorRatio = 100 is reported. The test is
// a ratio of standard deviations, so it does not depend on units. Only
// constant biases and scales that are estimated and have no prior of their
// own are tested (a prior, or a calibrated value, is the user's statement
// that the data need not determine it); random walks and states are not (a
// state may be determined by its prior and the motion alone: dead
// reckoning). It costs one linearisation and runs only when the problem
// has such a parameter.

#ifndef FGS_SOLVER_DETERMINACY_H_
#define FGS_SOLVER_DETERMINACY_H_

#include <vector>

#include "Eigen/Core"
#include "problems/least_squares.h"
#include "problems/status.h"
#include "solver/core/linearizer.h"

namespace fgs {

constexpr double kFollowsPriorRatio = 100.0;

// covs: the marginal covariance of each of the ordering's blocks at the
// problem's current point. An error naming the first parameter ("bias
// gnss", "scale wheel") whose spread follows the state prior.
Status CheckDeterminedByData(const LeastSquares& problem,
                             const Ordering& ordering,
                             const std::vector<Eigen::MatrixXd>& covs);

}  // namespace fgs

#endif  // FGS_SOLVER_DETERMINACY_H_
