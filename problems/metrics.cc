#include "problems/metrics.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Cholesky"
#include "factors/angles.h"

namespace fgs {
namespace {

// The regularised lower incomplete gamma function P(a, x).
double GammaP(double a, double x) {
  if (x <= 0.0) return 0.0;
  const double log_prefix = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1.0) {
    double sum = 1.0 / a, term = sum;
    for (int n = 1; n < 1000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::abs(term) < 1e-15 * std::abs(sum)) break;
    }
    return sum * std::exp(log_prefix);
  }
  // Continued fraction for Q(a, x) (modified Lentz).
  double b = x + 1.0 - a, c = 1e300, d = 1.0 / b, f = d;
  for (int i = 1; i < 1000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < 1e-300) d = 1e-300;
    c = b + an / c;
    if (std::abs(c) < 1e-300) c = 1e-300;
    d = 1.0 / d;
    const double delta = d * c;
    f *= delta;
    if (std::abs(delta - 1.0) < 1e-15) break;
  }
  return 1.0 - std::exp(log_prefix) * f;
}

}  // namespace

double ChiSquareQuantile(double p, double k) {
  double lo = 0.0, hi = std::max(1.0, k);
  while (GammaP(0.5 * k, 0.5 * hi) < p) hi *= 2.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (GammaP(0.5 * k, 0.5 * mid) < p)
      lo = mid;
    else
      hi = mid;
  }
  return 0.5 * (lo + hi);
}

double Nees(const Eigen::VectorXd& error, const Eigen::MatrixXd& P,
            const std::vector<int>& components) {
  const int d = static_cast<int>(components.size());
  Eigen::VectorXd e(d);
  Eigen::MatrixXd S(d, d);
  for (int a = 0; a < d; ++a) {
    e[a] = error[components[a]];
    for (int b = 0; b < d; ++b) S(a, b) = P(components[a], components[b]);
  }
  return e.dot(S.ldlt().solve(e));
}

Status EvaluateEstimates(const StateTable& estimates, const StateTable& truth,
                         Evaluation* ev) {
  *ev = Evaluation();
  const int n = estimates.dim;
  if (truth.dim > n) {
    return Status::AtLine(
        truth.path, 1,
        "the truth has more state columns (" + std::to_string(truth.dim) +
            ") than the estimates (" + std::to_string(n) + ")");
  }
  const bool ct = n == 5;
  std::vector<int> comps = truth.columns;
  std::sort(comps.begin(), comps.end());
  if (!truth.Has(0) || !truth.Has(1)) {
    return Status::AtLine(truth.path, 1,
                          "the truth must give x1 and x2 (the position)");
  }
  ev->has_velocity =
      ct ? truth.Has(2) && truth.Has(3) : truth.Has(2) && truth.Has(3);
  ev->has_heading = ct && truth.Has(3);
  ev->nees_dof = static_cast<int>(comps.size());
  double sp = 0, sv = 0, sh = 0, snees = 0;
  size_t j = 0;
  for (size_t i = 0; i < truth.t.size(); ++i) {
    const double t = truth.t[i];
    while (j < estimates.t.size() && estimates.t[j] < t - 1e-9) ++j;
    if (j == estimates.t.size() || std::abs(estimates.t[j] - t) > 1e-9)
      continue;
    const Eigen::VectorXd& xe = estimates.x[j];
    const Eigen::VectorXd& xt = truth.x[i];
    Eigen::VectorXd e = xe - xt;
    if (ct) e[3] = WrapAngle(e[3]);
    ++ev->rows;
    sp += e[0] * e[0] + e[1] * e[1];
    if (ev->has_velocity) {
      if (ct) {
        const double dx = xe[2] * std::cos(xe[3]) - xt[2] * std::cos(xt[3]);
        const double dy = xe[2] * std::sin(xe[3]) - xt[2] * std::sin(xt[3]);
        sv += dx * dx + dy * dy;
      } else {
        sv += e[2] * e[2] + e[3] * e[3];
      }
    }
    if (ev->has_heading) sh += e[3] * e[3];
    if (estimates.has_cov) snees += Nees(e, estimates.P[j], comps);
  }
  if (ev->rows == 0) {
    return Status::AtLine(truth.path, 0,
                          "no truth row has an estimate at its time");
  }
  const double N = ev->rows;
  ev->position_rmse = std::sqrt(sp / N);
  ev->velocity_rmse = std::sqrt(sv / N);
  ev->heading_rmse = std::sqrt(sh / N);
  if (estimates.has_cov) {
    ev->nees_mean = snees / N;
    const double dof = N * ev->nees_dof;
    ev->nees_low = ChiSquareQuantile(0.025, dof) / N;
    ev->nees_high = ChiSquareQuantile(0.975, dof) / N;
  }
  return Status::Ok();
}

}  // namespace fgs
