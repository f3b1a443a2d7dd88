// A start for the position from ranges to known points, when the prior
// knows the position where the data begin much worse than the ranges do
// (a prior long before the first row, as a calibrated setup applied to a
// later drive has; a prior with a wide position std).
//
// The ranges y_i of `range` sensors at known p_i in the first
// kMultilaterationSeconds of the log, each corrected by its sensor's bias
// and scale at their prior means, r_i = (y_i - b_i) / (1 + k_i), give
//
//   p^ = argmin_p  sum_i ((|p - p_i| - r_i) / sigma_i)^2,
//
// solved by Gauss-Newton from the centroid of the p_i and from points
// around it (the cost has a mirror minimum when the p_i are nearly
// collinear; the lowest is kept). Its covariance is (J^T J)^-1, inflated by
// the fit's chi2/dof where that is above 1 (the vehicle moves while the
// ranges arrive). It needs ranges from at least three points that are not
// collinear.

#ifndef FGS_SOLVER_START_POSITION_H_
#define FGS_SOLVER_START_POSITION_H_

#include "Eigen/Core"
#include "problems/factor_graph.h"

namespace fgs {

constexpr double kMultilaterationSeconds = 5.0;

// False if the ranges do not determine a position.
bool MultilateratedPosition(const FactorGraph& graph, Eigen::Vector2d* p,
                            Eigen::Matrix2d* cov);

struct PositionFix {
  Eigen::Vector2d p;
  Eigen::Matrix2d cov;
};

// The multilaterated position as a fix for the start filter's first state
// after the prior, when it is at least kMoreInformative times tighter (in
// variance, each axis) than P_first, the prior's covariance carried there.
// The filter then uses the ranges twice, which only its start can afford.
constexpr double kMoreInformative = 9.0;
bool StartPositionFromRanges(const FactorGraph& graph,
                             const Eigen::Matrix2d& P_first, PositionFix* fix);

}  // namespace fgs

#endif  // FGS_SOLVER_START_POSITION_H_
