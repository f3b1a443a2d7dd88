#include "problems/state_interpolation.h"

#include <algorithm>
#include <memory>

#include "ceres/cost_function.h"
#include "factors/angles.h"
#include "factors/motion_prediction.h"

namespace fgs {

Status CheckGivesEveryState(const StateTable& table, int dim) {
  for (int c = 0; c < dim; ++c) {
    if (!table.Has(c)) {
      return Status::AtLine(
          table.path, 1,
          "a starting point must give every state column x1..x" +
              std::to_string(dim) + "; x" + std::to_string(c + 1) +
              " is missing");
    }
  }
  if (table.t.empty()) return Status::AtLine(table.path, 0, "no rows");
  return Status::Ok();
}

void SetStatesFromTable(const StateTable& table, FactorGraph* graph) {
  const int n = graph->dim;
  const MotionModelInfo& motion = *graph->motion;
  const size_t m = table.t.size();
  for (int k = 0; k < graph->num_states(); ++k) {
    const double t = graph->times[k];
    double* x = graph->state(k);
    const size_t j = static_cast<size_t>(
        std::lower_bound(table.t.begin(), table.t.end(), t) - table.t.begin());
    if (j < m && table.t[j] == t) {
      for (int c = 0; c < n; ++c) x[c] = table.x[j][c];
    } else if (j == 0 || j == m) {
      const size_t from = j == 0 ? 0 : m - 1;
      motion.propagate(table.x[from].data(), t - table.t[from], x);
    } else {
      // The motion model's mean from the row before: consistent with the
      // motion factors (a straight line between the rows is not, and two
      // states milliseconds apart would start thousands of standard
      // deviations off).
      const double dt = t - table.t[j - 1];
      std::unique_ptr<ceres::CostFunction> cost(
          motion.create_cost(dt, graph->setup->motion_noise.data()));
      Eigen::VectorXd xb(n);
      motion.propagate(table.x[j - 1].data(), dt, xb.data());
      SolveMotionEnd(*cost, n, table.x[j - 1].data(), /*later=*/true,
                     xb.data());
      for (int c = 0; c < n; ++c) x[c] = xb[c];
    }
    for (int c = 0; c < n; ++c) {
      if (motion.IsAngle(c)) x[c] = WrapAngle(x[c]);
    }
  }
}

}  // namespace fgs
