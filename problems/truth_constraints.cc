#include "problems/truth_constraints.h"

#include <algorithm>
#include <cmath>

#include "Eigen/LU"
#include "ceres/manifold.h"
#include "factors/angles.h"
#include "problems/output_file.h"

namespace fgs {

std::vector<int> StateConstraints::Free(int k, int dim) const {
  std::vector<int> free;
  for (int i = 0; i < dim; ++i) {
    if (k >= static_cast<int>(fixed.size()) ||
        !std::binary_search(fixed[k].begin(), fixed[k].end(), i)) {
      free.push_back(i);
    }
  }
  return free;
}

Status CheckTruthCoversLog(const StateTable& truth,
                           const std::vector<Measurement>& rows,
                           const std::string& log_path) {
  if (rows.empty() || truth.t.empty()) return Status::Ok();
  const Measurement& first = rows.front();
  const Measurement& last = rows.back();
  if (truth.t.front() > first.t) {
    return Status::AtLine(
        truth.path, truth.lines.front(),
        "the truth starts at t=" + FormatDouble(truth.t.front()) +
            ", after the first row of " + log_path + " (line " +
            std::to_string(first.line) + ", t=" + FormatDouble(first.t) +
            "): a truth must cover the log's times");
  }
  if (truth.t.back() < last.t) {
    return Status::AtLine(
        truth.path, truth.lines.back(),
        "the truth ends at t=" + FormatDouble(truth.t.back()) +
            ", before the last row of " + log_path + " (line " +
            std::to_string(last.line) + ", t=" + FormatDouble(last.t) +
            "): a truth must cover the log's times");
  }
  return Status::Ok();
}

std::vector<double> TruthStateTimes(const StateTable& truth, double prior_t,
                                    const std::vector<Measurement>& rows) {
  const double end = rows.empty() ? prior_t : rows.back().t;
  std::vector<double> times;
  for (double t : truth.t) {
    if (t < prior_t) continue;
    times.push_back(t);
    if (t >= end) break;
  }
  return times;
}

void InitializeFromTruth(const StateTable& truth, FactorGraph* graph) {
  const int n = graph->dim;
  const size_t m = truth.t.size();
  if (m < 2) return;
  const bool ct = graph->state_type == StateType::kCt;
  const bool has_p = truth.Has(0) && truth.Has(1);
  // The derived full state at each truth time; NaN where not determined.
  std::vector<Eigen::VectorXd> x(m, Eigen::VectorXd::Constant(n, NAN));
  // Unwrapped heading (given, or the course from the positions).
  std::vector<double> heading(m, NAN);
  for (size_t j = 0; j < m; ++j) {
    const size_t a = j == 0 ? 0 : j - 1;
    const size_t b = j + 1 == m ? j : j + 1;
    const double dt = truth.t[b] - truth.t[a];
    if (has_p) {
      const double d1 = (truth.x[b][0] - truth.x[a][0]) / dt;
      const double d2 = (truth.x[b][1] - truth.x[a][1]) / dt;
      if (!ct) {
        x[j][2] = d1;
        x[j][3] = d2;
      } else {
        x[j][2] = std::hypot(d1, d2);
        if (!truth.Has(3) && x[j][2] > 1e-6) heading[j] = std::atan2(d2, d1);
      }
    }
    if (ct && truth.Has(3)) heading[j] = truth.x[j][3];
  }
  if (ct) {
    // Unwrap, carrying the last known heading over gaps (at rest).
    double previous = NAN;
    for (size_t j = 0; j < m; ++j) {
      if (std::isnan(heading[j])) heading[j] = previous;
      if (!std::isnan(previous) && !std::isnan(heading[j])) {
        heading[j] = previous + WrapAngle(heading[j] - previous);
      }
      previous = heading[j];
    }
    for (size_t j = 0; j < m; ++j) {
      const size_t a = j == 0 ? 0 : j - 1;
      const size_t b = j + 1 == m ? j : j + 1;
      x[j][3] = heading[j];
      x[j][4] = (heading[b] - heading[a]) / (truth.t[b] - truth.t[a]);
    }
  }
  size_t j = 0;
  for (int k = 0; k < graph->num_states(); ++k) {
    const double t = graph->times[k];
    while (j < m && truth.t[j] < t) ++j;
    if (j == m) break;
    Eigen::VectorXd v;
    if (truth.t[j] == t || j == 0) {
      if (truth.t[j] != t) continue;  // before the truth
      v = x[j];
    } else {
      const double s = (t - truth.t[j - 1]) / (truth.t[j] - truth.t[j - 1]);
      v = x[j - 1] + s * (x[j] - x[j - 1]);
    }
    double* state = graph->state(k);
    for (int c = 0; c < n; ++c) {
      if (std::isfinite(v[c])) {
        state[c] = StateIsAngle(graph->state_type, c) ? WrapAngle(v[c]) : v[c];
      }
    }
  }
}

namespace {

// Solves motion k (states k, k + 1) for zero residual in one of its states,
// the other held. Keeps the start if Newton's method fails.
void SolveMotion(FactorGraph* graph, int k, bool for_later) {
  const ceres::CostFunction& cost = *graph->motion_costs[k];
  const int n = graph->dim;
  const int m = cost.num_residuals();
  if (m != n) return;
  double* x = graph->state(for_later ? k + 1 : k);
  const Eigen::VectorXd start = Eigen::Map<Eigen::VectorXd>(x, n);
  Eigen::VectorXd r(m);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jac(m,
                                                                             n);
  double* params[] = {graph->state(k), graph->state(k + 1)};
  double* jacobians[] = {nullptr, nullptr};
  jacobians[for_later ? 1 : 0] = jac.data();
  Eigen::Map<Eigen::VectorXd> xv(x, n);
  for (int it = 0; it < 6; ++it) {
    if (!cost.Evaluate(params, r.data(), jacobians) || !r.allFinite() ||
        !jac.allFinite()) {
      xv = start;
      return;
    }
    const Eigen::VectorXd dx = jac.fullPivLu().solve(r);
    if (!dx.allFinite()) {
      xv = start;
      return;
    }
    xv -= dx;
    if (dx.norm() < 1e-13 * (1.0 + xv.norm())) break;
  }
  if (!xv.allFinite()) xv = start;
}

}  // namespace

void PredictFreeStates(const StateConstraints& constraints,
                       FactorGraph* graph) {
  const int num_states = graph->num_states();
  auto anchored = [&](int k) {
    return k < static_cast<int>(constraints.fixed.size()) &&
           !constraints.fixed[k].empty();
  };
  int k = 0;
  while (k < num_states) {
    if (anchored(k)) {
      ++k;
      continue;
    }
    int end = k;  // the run [k, end) of free states
    while (end < num_states && !anchored(end)) ++end;
    const bool has_before = k > 0;
    const bool has_after = end < num_states;
    if (has_before || has_after) {
      const double middle =
          has_before && has_after
              ? 0.5 * (graph->times[k - 1] + graph->times[end])
              : (has_before ? graph->times[end - 1] + 1.0
                            : graph->times[k] - 1.0);
      for (int j = k; j < end && graph->times[j] <= middle; ++j) {
        if (has_before) SolveMotion(graph, j - 1, /*for_later=*/true);
      }
      for (int j = end - 1; j >= k && graph->times[j] > middle; --j) {
        if (has_after) SolveMotion(graph, j, /*for_later=*/false);
      }
    }
    k = end;
  }
}

void ApplyTruth(const StateTable& truth, FactorGraph* graph,
                StateConstraints* constraints) {
  const int n = graph->dim;
  const int num_states = graph->num_states();
  constraints->fixed.assign(num_states, {});
  std::vector<int> given = truth.columns;
  std::sort(given.begin(), given.end());
  if (given.empty() || truth.t.empty()) return;
  size_t j = 0;  // truth.t[j - 1] < t <= truth.t[j]
  for (int k = 0; k < num_states; ++k) {
    const double t = graph->times[k];
    while (j < truth.t.size() && truth.t[j] < t) ++j;
    double* x = graph->state(k);
    if (j < truth.t.size() && truth.t[j] == t) {
      for (int c : given) x[c] = truth.x[j][c];
      constraints->fixed[k] = given;
      continue;
    }
    if (j == 0 || j == truth.t.size()) continue;  // outside the truth
    const double s = (t - truth.t[j - 1]) / (truth.t[j] - truth.t[j - 1]);
    for (int c : given) {
      const double a = truth.x[j - 1][c];
      double d = truth.x[j][c] - a;
      if (StateIsAngle(graph->state_type, c)) d = WrapAngle(d);
      x[c] = a + s * d;
    }
  }
  ceres::Problem& problem = *graph->problem;
  for (int k = 0; k < num_states; ++k) {
    if (constraints->fixed[k].empty()) continue;
    if (static_cast<int>(constraints->fixed[k].size()) == n) {
      problem.SetParameterBlockConstant(graph->state(k));
    } else {
      problem.SetManifold(graph->state(k),
                          new ceres::SubsetManifold(n, constraints->fixed[k]));
    }
  }
}

}  // namespace fgs
