#include "problems/truth_constraints.h"

#include <algorithm>
#include <cmath>

#include "factors/angles.h"
#include "factors/motion_prediction.h"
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
  const MotionModelInfo& motion = *graph->motion;
  const size_t m = truth.t.size();
  if (m < 2 || !truth.Has(0) || !truth.Has(1)) return;
  // The state each truth row implies: its position, the velocity of the
  // positions by central differences, the given components as given. An
  // angle the velocity does not determine (at rest) keeps the last one.
  std::vector<Eigen::VectorXd> x(m, Eigen::VectorXd(n));
  std::vector<double> last_angle(n, 0.0);
  for (size_t j = 0; j < m; ++j) {
    const size_t a = j == 0 ? 0 : j - 1;
    const size_t b = j + 1 == m ? j : j + 1;
    const double dt = truth.t[b] - truth.t[a];
    const double p[2] = {truth.x[j][0], truth.x[j][1]};
    const double v[2] = {(truth.x[b][0] - truth.x[a][0]) / dt,
                         (truth.x[b][1] - truth.x[a][1]) / dt};
    motion.from_position_velocity(p, v, x[j].data());
    const bool moving = std::hypot(v[0], v[1]) > 1e-3;
    for (int c = 0; c < n; ++c) {
      if (truth.Has(c)) x[j][c] = truth.x[j][c];
      if (!motion.IsAngle(c)) continue;
      if (!truth.Has(c) && !moving && j > 0) x[j][c] = last_angle[c];
      // Unwrapped along the truth, so that interpolation takes short arcs.
      if (j > 0) x[j][c] = last_angle[c] + WrapAngle(x[j][c] - last_angle[c]);
      last_angle[c] = x[j][c];
    }
  }
  size_t j = 0;
  for (int k = 0; k < graph->num_states(); ++k) {
    const double t = graph->times[k];
    while (j < m && truth.t[j] < t) ++j;
    if (j == m) break;
    Eigen::VectorXd v;
    if (truth.t[j] == t) {
      v = x[j];
    } else if (j == 0) {
      continue;  // before the truth
    } else {
      const double s = (t - truth.t[j - 1]) / (truth.t[j] - truth.t[j - 1]);
      v = x[j - 1] + s * (x[j] - x[j - 1]);
    }
    double* state = graph->state(k);
    for (int c = 0; c < n; ++c) {
      state[c] = motion.IsAngle(c) ? WrapAngle(v[c]) : v[c];
    }
  }
}

namespace {

// Solves motion k (states k, k + 1) for zero residual in one of its states,
// the other held (keeping the start if Newton's method fails).
void SolveMotion(FactorGraph* graph, int k, bool for_later) {
  SolveMotionEnd(graph->motion_cost(k), graph->dim,
                 graph->state(for_later ? k : k + 1), for_later,
                 graph->state(for_later ? k + 1 : k));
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
      if (graph->motion->IsAngle(c)) d = WrapAngle(d);
      x[c] = a + s * d;
    }
  }
  for (int k = 0; k < num_states; ++k) {
    ParameterBlock& b = graph->problem->parameter(graph->state_block[k]);
    b.fixed = 0;
    for (int c : constraints->fixed[k]) b.fixed |= 1u << c;
    b.constant = static_cast<int>(constraints->fixed[k].size()) == n;
  }
}

}  // namespace fgs
