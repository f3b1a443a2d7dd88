#include "problems/metrics.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "Eigen/Cholesky"
#include "factors/angles.h"
#include "factors/motion_registry.h"
#include "problems/output_file.h"
#include "unsupported/Eigen/FFT"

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

double EffectiveSampleSize(const std::vector<double>& series) {
  const int n = static_cast<int>(series.size());
  if (n == 0) return 0.0;
  double mean = 0.0;
  for (const double v : series) mean += v;
  mean /= n;
  // The sample autocovariances gamma_k (divisor n, a positive-definite
  // sequence), every lag at once: the inverse FFT of the power spectrum of
  // the centred series, zero-padded to twice its length (no wrap-around).
  size_t padded_size = 1;
  while (padded_size < 2 * series.size()) padded_size *= 2;
  std::vector<double> padded(padded_size, 0.0);
  for (int i = 0; i < n; ++i) padded[i] = series[i] - mean;
  Eigen::FFT<double> fft;
  std::vector<std::complex<double>> spectrum;
  fft.fwd(spectrum, padded);
  for (std::complex<double>& c : spectrum) c = std::norm(c);
  std::vector<double> autocov;
  fft.inv(autocov, spectrum);
  auto gamma = [&](int k) { return autocov[k] / n; };
  double gamma0 = 0.0;
  for (int i = 0; i < n; ++i) gamma0 += padded[i] * padded[i];
  gamma0 /= n;
  if (!(gamma0 > 0.0)) return n;  // constant: no correlation to speak of
  // Geyer's initial positive sequence of the pair sums, made monotone.
  double sum = 0.0, previous = std::numeric_limits<double>::infinity();
  for (int m = 0; 2 * m + 1 < n; ++m) {
    double g = gamma(2 * m) + gamma(2 * m + 1);
    if (!(g > 0.0)) break;
    g = std::min(g, previous);
    sum += g;
    previous = g;
  }
  const double tau = (-gamma0 + 2.0 * sum) / gamma0;
  if (!(tau > 1.0)) return n;
  return std::max(1.0, n / tau);
}

namespace {

// The p-quantile of the standard normal distribution.
double NormalQuantile(double p) {
  double lo = -40.0, hi = 40.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p)
      lo = mid;
    else
      hi = mid;
  }
  return 0.5 * (lo + hi);
}

double ChiSquareQuantileForLargeDof(double p, double k) {
  if (k <= 1e4) return ChiSquareQuantile(p, k);
  const double a = 2.0 / (9.0 * k);
  const double c = 1.0 - a + NormalQuantile(p) * std::sqrt(a);
  return k * c * c * c;
}

// The registered model of that dimension, or nullptr.
const MotionModelInfo* ModelOfDim(int dim) {
  for (const MotionModelInfo& m : MotionModels()) {
    if (m.dim == dim) return &m;
  }
  return nullptr;
}

std::string ModelName(int dim) {
  const MotionModelInfo* m = ModelOfDim(dim);
  return m == nullptr ? "no registered model" : m->name;
}

// If the table's columns are exactly x1..xk, the whole state of a model of
// dimension k other than `dim`, returns k; else 0.
int WholeStateOfOtherModel(const StateTable& table, int dim) {
  std::vector<int> comps = table.columns;
  std::sort(comps.begin(), comps.end());
  const int k = static_cast<int>(comps.size());
  for (int i = 0; i < k; ++i) {
    if (comps[i] != i) return 0;
  }
  if (k == dim || ModelOfDim(k) == nullptr) return 0;
  return k;
}

std::string ColumnRange(int k) { return "x1..x" + std::to_string(k); }

}  // namespace

void MeanChiSquareInterval(double n, double dof, double confidence, double* low,
                           double* high) {
  const double k = n * dof;
  *low = ChiSquareQuantileForLargeDof(0.5 * (1.0 - confidence), k) / n;
  *high = ChiSquareQuantileForLargeDof(0.5 * (1.0 + confidence), k) / n;
}

Status CheckStateTableAgainstSetup(const StateTable& table, bool is_truth,
                                   const Setup& setup) {
  const int dim = setup.state_dim();
  const std::string model = setup.motion->name;
  if (!is_truth) {
    if (table.dim != dim) {
      return Status::AtLine(
          table.path, 1,
          std::to_string(table.dim) + " state columns, but the state of " +
              setup.path + " (" + model + ") has " + std::to_string(dim));
    }
    return Status::Ok();
  }
  if (const int k = WholeStateOfOtherModel(table, dim); k != 0) {
    return Status::AtLine(
        table.path, 1,
        "the truth's columns " + ColumnRange(k) + " are the whole " +
            ModelName(k) + " state (" + std::to_string(k) +
            " components), but the state of " + setup.path + " is " + model +
            " (" + std::to_string(dim) + " components)");
  }
  int max_column = 0;
  for (const int c : table.columns) max_column = std::max(max_column, c + 1);
  if (max_column > dim) {
    return Status::AtLine(table.path, 1,
                          "column x" + std::to_string(max_column) +
                              " is not in the state of " + setup.path + " (" +
                              model + ", " + std::to_string(dim) +
                              " components)");
  }
  return Status::Ok();
}

Status EvaluateEstimates(const StateTable& estimates, const StateTable& truth,
                         Evaluation* ev) {
  return EvaluateEstimates(estimates, truth, EvaluateOptions(), ev);
}

Status EvaluateEstimates(const StateTable& estimates, const StateTable& truth,
                         const EvaluateOptions& options, Evaluation* ev) {
  *ev = Evaluation();
  const int n = estimates.dim;
  std::vector<int> comps = truth.columns;
  std::sort(comps.begin(), comps.end());
  if (!comps.empty() && comps.back() >= n) {
    return Status::AtLine(
        truth.path, 1,
        "the truth has column x" + std::to_string(comps.back() + 1) +
            ", but the estimates " + estimates.path + " have " +
            std::to_string(n) + " state columns (" + ModelName(n) + ")");
  }
  if (const int k = WholeStateOfOtherModel(truth, n); k != 0) {
    return Status::AtLine(
        truth.path, 1,
        "the truth's columns " + ColumnRange(k) + " are the whole " +
            ModelName(k) + " state (" + std::to_string(k) +
            " components), but the estimates " + estimates.path + " have " +
            std::to_string(n) + " state columns (" + ModelName(n) + ")");
  }
  if (!truth.Has(0) || !truth.Has(1)) {
    return Status::AtLine(truth.path, 1,
                          "the truth must give x1 and x2 (the position)");
  }
  const bool ct = n == 5;
  ev->has_velocity = truth.Has(2) && truth.Has(3);
  ev->has_heading = ct && truth.Has(3);
  ev->has_nees = estimates.has_cov;
  ev->nees_dof = static_cast<int>(comps.size());
  const double tol = options.time_tolerance;
  std::vector<bool> estimate_matched(estimates.t.size(), false);
  double sp = 0, sv = 0, sh = 0, snees = 0;
  size_t j = 0;  // the first estimate not before t - tol
  for (size_t i = 0; i < truth.t.size(); ++i) {
    const double t = truth.t[i];
    while (j < estimates.t.size() && estimates.t[j] < t - tol) ++j;
    // The nearest estimate within the tolerance, if any.
    size_t best = estimates.t.size();
    for (size_t k = j; k < estimates.t.size() && estimates.t[k] <= t + tol;
         ++k) {
      if (best == estimates.t.size() ||
          std::abs(estimates.t[k] - t) < std::abs(estimates.t[best] - t)) {
        best = k;
      }
    }
    if (best == estimates.t.size()) {
      ++ev->truth_without_estimate;
      continue;
    }
    estimate_matched[best] = true;
    const Eigen::VectorXd& xe = estimates.x[best];
    const Eigen::VectorXd& xt = truth.x[i];
    // The error over the truth's components (NaN elsewhere).
    Eigen::VectorXd e =
        Eigen::VectorXd::Constant(n, std::numeric_limits<double>::quiet_NaN());
    for (const int c : comps) e[c] = xe[c] - xt[c];
    if (ct && truth.Has(3)) e[3] = WrapAngle(e[3]);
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
    if (estimates.has_cov) {
      ev->nees.push_back(Nees(e, estimates.P[best], comps));
      snees += ev->nees.back();
    }
  }
  ev->estimates_without_truth = static_cast<int>(
      std::count(estimate_matched.begin(), estimate_matched.end(), false));
  if (ev->rows == 0) {
    std::string span = "";
    if (!truth.t.empty() && !estimates.t.empty()) {
      span = " (its " + std::to_string(truth.t.size()) + " rows lie in [" +
             FormatDouble(truth.t.front()) + ", " +
             FormatDouble(truth.t.back()) + "] s, the " +
             std::to_string(estimates.t.size()) + " estimates of " +
             estimates.path + " in [" + FormatDouble(estimates.t.front()) +
             ", " + FormatDouble(estimates.t.back()) + "] s)";
    }
    return Status::AtLine(truth.path, 0,
                          "no truth row has an estimate within " +
                              FormatDouble(tol) + " s of its time" + span);
  }
  const double N = ev->rows;
  ev->position_rmse = std::sqrt(sp / N);
  ev->velocity_rmse = std::sqrt(sv / N);
  ev->heading_rmse = std::sqrt(sh / N);
  if (estimates.has_cov) {
    ev->nees_mean = snees / N;
    ev->nees_effective_rows = EffectiveSampleSize(ev->nees);
    MeanChiSquareInterval(ev->nees_effective_rows, ev->nees_dof, 0.95,
                          &ev->nees_low, &ev->nees_high);
  }
  return Status::Ok();
}

std::string FormatEvaluation(const Evaluation& ev,
                             const EvaluateOptions& options) {
  std::string out;
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "rows %d (matched within %g s; truth rows without estimate "
                "%d, estimates without truth %d)\n",
                ev.rows, options.time_tolerance, ev.truth_without_estimate,
                ev.estimates_without_truth);
  out += buf;
  std::snprintf(buf, sizeof(buf), "position_rmse %.6g\n", ev.position_rmse);
  out += buf;
  if (ev.has_velocity) {
    std::snprintf(buf, sizeof(buf), "velocity_rmse %.6g\n", ev.velocity_rmse);
    out += buf;
  }
  if (ev.has_heading) {
    std::snprintf(buf, sizeof(buf), "heading_rmse %.6g\n", ev.heading_rmse);
    out += buf;
  }
  if (ev.has_nees) {
    const double eff = std::round(ev.nees_effective_rows);
    std::snprintf(buf, sizeof(buf),
                  "nees %.6g (%d dof per row; effective sample size %.0f of "
                  "%d rows; 95%% interval of the mean for %.0f independent "
                  "samples [%.6g, %.6g]: %s)\n",
                  ev.nees_mean, ev.nees_dof, eff, ev.rows, eff, ev.nees_low,
                  ev.nees_high, ev.nees_inside() ? "inside" : "outside");
    out += buf;
  }
  return out;
}

}  // namespace fgs
