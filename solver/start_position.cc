#include "solver/start_position.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/LU"
#include "Eigen/SVD"

namespace fgs {
namespace {

struct RangeRow {
  Eigen::Vector2d at;
  double r = 0.0;
  double sigma = 1.0;
};

// Gauss-Newton from p; the cost at the end (+infinity if it fails).
double Solve(const std::vector<RangeRow>& rows, Eigen::Vector2d* p,
             Eigen::Matrix2d* information) {
  double cost = std::numeric_limits<double>::infinity();
  for (int it = 0; it < 50; ++it) {
    Eigen::Matrix2d H = Eigen::Matrix2d::Zero();
    Eigen::Vector2d g = Eigen::Vector2d::Zero();
    double c = 0.0;
    for (const RangeRow& row : rows) {
      const Eigen::Vector2d d = *p - row.at;
      const double n = d.norm();
      if (!(n > 1e-9)) continue;
      const double e = (n - row.r) / row.sigma;
      const Eigen::Vector2d j = d / (n * row.sigma);
      H += j * j.transpose();
      g += j * e;
      c += e * e;
    }
    cost = c;
    *information = H;
    Eigen::LDLT<Eigen::Matrix2d> ldlt(H);
    if (ldlt.info() != Eigen::Success)
      return std::numeric_limits<double>::infinity();
    const Eigen::Vector2d step = ldlt.solve(g);
    if (!step.allFinite()) return std::numeric_limits<double>::infinity();
    *p -= step;
    if (step.norm() < 1e-9 * (1.0 + p->norm())) break;
  }
  return cost;
}

}  // namespace

bool MultilateratedPosition(const FactorGraph& graph, Eigen::Vector2d* p,
                            Eigen::Matrix2d* cov) {
  const Setup& setup = *graph.setup;
  std::vector<RangeRow> rows;
  std::vector<Eigen::Vector2d> points;
  double t0 = std::numeric_limits<double>::quiet_NaN();
  for (const MeasurementEntry& m : graph.measurements) {
    const SensorSpec& spec = setup.sensors[m.sensor];
    if (std::strcmp(spec.type->name, "range") != 0) continue;
    const double t = graph.times[m.state];
    if (std::isnan(t0)) t0 = t;
    if (t > t0 + kMultilaterationSeconds) break;
    const double b = spec.bias.value.size() == 1 ? spec.bias.value[0] : 0.0;
    const double k = spec.scale.enabled() ? spec.scale.value[0] : 0.0;
    if (!(1.0 + k > 0.0)) continue;
    RangeRow row;
    row.at = spec.position;
    row.r = (m.y[0] - b) / (1.0 + k);
    row.sigma = std::sqrt(spec.R(0, 0)) / (1.0 + k);
    rows.push_back(row);
    bool known = false;
    for (const Eigen::Vector2d& q : points) known = known || q == row.at;
    if (!known) points.push_back(row.at);
  }
  if (points.size() < 3 || rows.size() < 3) return false;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& q : points) centre += q;
  centre /= static_cast<double>(points.size());
  Eigen::MatrixXd spread(2, points.size());
  for (size_t i = 0; i < points.size(); ++i) spread.col(i) = points[i] - centre;
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(spread);
  const Eigen::Vector2d sv = svd.singularValues();
  if (!(sv[1] > 1e-3 * sv[0])) return false;  // collinear points
  const double reach = sv[0] / std::sqrt(static_cast<double>(points.size()));
  double best = std::numeric_limits<double>::infinity();
  Eigen::Matrix2d best_information;
  for (int s = 0; s < 9; ++s) {
    Eigen::Vector2d q = centre;
    if (s > 0) {
      const double a = 2.0 * M_PI * (s - 1) / 8.0;
      q += 2.0 * reach * Eigen::Vector2d(std::cos(a), std::sin(a));
    }
    Eigen::Matrix2d information;
    const double c = Solve(rows, &q, &information);
    if (c < best) {
      best = c;
      *p = q;
      best_information = information;
    }
  }
  if (!std::isfinite(best)) return false;
  const double dof = static_cast<double>(rows.size()) - 2.0;
  const double inflation = dof > 0.0 ? std::max(1.0, best / dof) : 1.0;
  *cov = inflation * best_information.inverse();
  return cov->allFinite();
}

bool StartPositionFromRanges(const FactorGraph& graph,
                             const Eigen::Matrix2d& P_first, PositionFix* fix) {
  if (!MultilateratedPosition(graph, &fix->p, &fix->cov)) return false;
  for (int i = 0; i < 2; ++i) {
    if (!(P_first(i, i) > kMoreInformative * fix->cov(i, i))) return false;
  }
  return true;
}

}  // namespace fgs
