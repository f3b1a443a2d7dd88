#include "solver/filter_update.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "factors/angles.h"

namespace fgs {
namespace {

constexpr int kMaxIterations = 10;
constexpr int kMaxHalvings = 10;
// A start a row's position gives is tried when the row's innovation at the
// prediction lies more than this many of its standard deviations (S = J P
// J^T + I, whitened) from zero.
constexpr double kStartDistance = 3.0;
// The linearisation error a used row may have at its inputs' sigma points,
// in noise standard deviations; below kScreen at the screening points the
// row passes without the full test.
constexpr double kMaxLinearizationError = 1.0;
constexpr double kScreen = 0.1;
// A step of less than 1e-4 posterior standard deviations (its square here)
// ends the iteration, untaken. The update only starts the batch solve,
// which that much does not change; an absolute test would chase rounding
// up to kMaxIterations. A linear row's second step is of rounding size, so
// its update stays the exact Kalman update.
constexpr double kNegligibleStep = 1e-8;

// y += alpha A(:, 0:cols) x, and y += A(:, 0:cols)^T x: plain loops, as
// in FilterUpdate::FactorInnovation.
void AddProduct(const Eigen::MatrixXd& a, int cols, const double* x,
                double alpha, double* y) {
  const int m = static_cast<int>(a.rows());
  for (int c = 0; c < cols; ++c) {
    const double* col = a.data() + static_cast<size_t>(c) * m;
    const double xc = alpha * x[c];
    for (int i = 0; i < m; ++i) y[i] += col[i] * xc;
  }
}
void AddTransposedProduct(const Eigen::MatrixXd& a, int cols, const double* x,
                          double* y) {
  const int m = static_cast<int>(a.rows());
  for (int c = 0; c < cols; ++c) {
    const double* col = a.data() + static_cast<size_t>(c) * m;
    double v = 0.0;
    for (int i = 0; i < m; ++i) v += col[i] * x[i];
    y[c] += v;
  }
}

}  // namespace

FilterUpdate::FilterUpdate(const FilterLayout& layout, const FactorGraph& graph)
    : layout_(layout), graph_(graph), s_angle_(layout.s_dim(), false) {
  const int n = layout.n();
  for (int i = 0; i < n; ++i) s_angle_[i] = graph.motion->IsAngle(i);
  for (size_t s = 0; s < graph.sensors.size(); ++s) {
    const int c = layout.clone_of(static_cast<int>(s));
    if (c < 0) continue;
    for (int i = 0; i < n; ++i) s_angle_[c + i] = graph.motion->IsAngle(i);
  }
}

void FilterUpdate::Difference(const Eigen::VectorXd& a,
                              const Eigen::VectorXd& b,
                              Eigen::VectorXd* d) const {
  *d = a - b;
  for (int i = 0; i < d->size(); ++i) {
    if (s_angle_[i]) (*d)[i] = WrapAngle((*d)[i]);
  }
}

void FilterUpdate::Wrap(Eigen::VectorXd* s) const {
  for (int i = 0; i < s->size(); ++i) {
    if (s_angle_[i]) (*s)[i] = WrapAngle((*s)[i]);
  }
}

bool FilterUpdate::Linearize(const std::vector<int>& rows,
                             const Eigen::VectorXd& s) {
  int m = 0;
  for (int e : rows) {
    m += graph_.problem->residual(graph_.measurements[e].residual)
             .cost->num_residuals();
  }
  r_.resize(m);
  J_.resize(m, layout_.dim());
  int at = 0;
  for (int e : rows) {
    const MeasurementEntry& entry = graph_.measurements[e];
    const int me =
        graph_.problem->residual(entry.residual).cost->num_residuals();
    if (!layout_.EvaluateRow(entry, s, r_.data() + at, J_.middleRows(at, me))) {
      return false;
    }
    at += me;
  }
  return true;
}

double FilterUpdate::PriorMerit(const Eigen::VectorXd& s,
                                const Eigen::VectorXd& s_hat) const {
  Difference(s, s_hat, &prior_d_);
  prior_solved_ = prior_d_;
  pss_ldlt_.solveInPlace(prior_solved_);
  return 0.5 * prior_d_.dot(prior_solved_);
}

double FilterUpdate::Merit(const std::vector<int>& rows,
                           const Eigen::VectorXd& s,
                           const Eigen::VectorXd& s_hat) {
  double merit = PriorMerit(s, s_hat);
  for (int e : rows) {
    const MeasurementEntry& entry = graph_.measurements[e];
    const int me =
        graph_.problem->residual(entry.residual).cost->num_residuals();
    row_r_.resize(me);
    if (!layout_.EvaluateRow(entry, s, row_r_.data())) {
      return std::numeric_limits<double>::infinity();
    }
    for (double v : row_r_) merit += 0.5 * v * v;
  }
  return std::isfinite(merit) ? merit : std::numeric_limits<double>::infinity();
}

double FilterUpdate::LinearizedMerit(const Eigen::VectorXd& s,
                                     const Eigen::VectorXd& s_hat) const {
  double merit = PriorMerit(s, s_hat);
  for (int i = 0; i < r_.size(); ++i) merit += 0.5 * r_[i] * r_[i];
  return std::isfinite(merit) ? merit : std::numeric_limits<double>::infinity();
}

bool FilterUpdate::FactorInnovation(const Eigen::Ref<const Eigen::MatrixXd>& J,
                                    const Eigen::MatrixXd& P) {
  // Plain loops: at these sizes (a few rows, a state of a few entries)
  // Eigen's dynamic-size dispatch costs more than the arithmetic.
  const int m = static_cast<int>(J.rows()), d = static_cast<int>(J.cols());
  const int j_stride = static_cast<int>(J.outerStride());
  const double* j = J.data();
  JP_.resize(m, d);
  double* jp = JP_.data();
  for (int c = 0; c < d; ++c) {
    const double* p = P.data() + static_cast<size_t>(c) * d;
    for (int i = 0; i < m; ++i) {
      double v = 0.0;
      for (int k = 0; k < d; ++k) v += j[i + k * j_stride] * p[k];
      jp[i + c * m] = v;
    }
  }
  // The lower triangle of S = J P J^T + I, then L with L L^T = S over it.
  S_.resize(m, m);
  double* l = S_.data();
  for (int c = 0; c < m; ++c) {
    for (int i = c; i < m; ++i) {
      double v = i == c ? 1.0 : 0.0;
      for (int k = 0; k < d; ++k) {
        v += jp[i + static_cast<size_t>(k) * m] *
             j[c + static_cast<size_t>(k) * j_stride];
      }
      l[i + c * m] = v;
    }
  }
  for (int c = 0; c < m; ++c) {
    double diag = l[c + c * m];
    for (int k = 0; k < c; ++k) diag -= l[c + k * m] * l[c + k * m];
    if (!(diag > 0.0) || !std::isfinite(diag)) return false;
    const double root = std::sqrt(diag);
    l[c + c * m] = root;
    for (int i = c + 1; i < m; ++i) {
      double v = l[i + c * m];
      for (int k = 0; k < c; ++k) v -= l[i + k * m] * l[c + k * m];
      l[i + c * m] = v / root;
    }
  }
  return true;
}

void FilterUpdate::SolveInnovation(double* x, int cols) const {
  const int m = static_cast<int>(S_.rows());
  const double* l = S_.data();
  for (int col = 0; col < cols; ++col) {
    double* b = x + static_cast<size_t>(col) * m;
    for (int i = 0; i < m; ++i) {  // L y = b
      double v = b[i];
      for (int k = 0; k < i; ++k) v -= l[i + k * m] * b[k];
      b[i] = v / l[i + i * m];
    }
    for (int i = m - 1; i >= 0; --i) {  // L^T x = y
      double v = b[i];
      for (int k = i + 1; k < m; ++k) v -= l[k + i * m] * b[k];
      b[i] = v / l[i + i * m];
    }
  }
}

double FilterUpdate::Iterate(const std::vector<int>& rows,
                             const Eigen::VectorXd& s_hat,
                             const Eigen::MatrixXd& P, bool linearized,
                             Eigen::VectorXd* s) {
  const int ds = layout_.s_dim();
  // at_s: r_ and J_ hold the rows at *s. A trial point is linearised
  // right away, so that an accepted step needs no second evaluation there.
  bool at_s = linearized || Linearize(rows, *s);
  double merit = at_s ? LinearizedMerit(*s, s_hat) : Merit(rows, *s, s_hat);
  for (int it = 0; it < kMaxIterations && std::isfinite(merit); ++it) {
    if (!at_s && !(at_s = Linearize(rows, *s))) break;
    Difference(s_hat, *s, &step_);
    nu_ = -r_;
    AddProduct(J_, ds, step_.data(), -1.0, nu_.data());
    if (!FactorInnovation(J_, P)) break;
    SolveInnovation(nu_.data(), 1);
    next_ = s_hat;
    AddTransposedProduct(JP_, ds, nu_.data(), next_.data());
    Wrap(&next_);
    Difference(next_, *s, &step_);
    // A rise of rounding size is no rise: the merit's prior term is a
    // solve with P_ss, whose condition number small process noises make
    // large, and the exact Kalman step of a linear update must pass.
    const double slack = 1e-9 * (1.0 + merit);
    // The step's squared length in the posterior's scale.
    prior_solved_ = step_;
    pss_ldlt_.solveInPlace(prior_solved_);
    j_step_.setZero(J_.rows());
    AddProduct(J_, ds, step_.data(), 1.0, j_step_.data());
    const double moved = step_.dot(prior_solved_) + j_step_.squaredNorm();
    // A negligible step (kNegligibleStep) is not taken: *s is the
    // solution, and r_ and J_ stay at it.
    if (moved < kNegligibleStep) break;
    bool at_next = Linearize(rows, next_);
    double next_merit =
        at_next ? LinearizedMerit(next_, s_hat) : Merit(rows, next_, s_hat);
    for (int h = 0; h < kMaxHalvings && !(next_merit <= merit + slack); ++h) {
      next_ = *s + std::pow(0.5, h + 1) * step_;
      Wrap(&next_);
      next_merit = Merit(rows, next_, s_hat);
      at_next = false;
    }
    if (!(next_merit <= merit + slack)) {  // no step lowers the merit
      at_s = false;                        // r_, J_ are at a trial point
      break;
    }
    s->swap(next_);
    merit = next_merit;
    at_s = at_next;
  }
  linearized_at_result_ = at_s;
  return merit;
}

std::vector<Eigen::VectorXd> FilterUpdate::PositionStarts(
    const std::vector<int>& rows, const Eigen::VectorXd& s_hat,
    const Eigen::MatrixXd& P, bool linearized) {
  std::vector<Eigen::VectorXd> starts;
  int at = 0;
  for (int e : rows) {
    const MeasurementEntry& entry = graph_.measurements[e];
    const int me =
        graph_.problem->residual(entry.residual).cost->num_residuals();
    const int row_at = at;
    at += me;
    const SensorSpec& spec = graph_.setup->sensors[entry.sensor];
    const SensorTypeInfo& type = *spec.type;
    if (type.invert_position == nullptr) continue;
    // y less the bias at its current value (a walk's in s).
    double y[2];
    for (int i = 0; i < type.dim; ++i) y[i] = entry.y[i];
    const SensorBlocks& b = graph_.sensors[entry.sensor];
    if (b.bias_model == ParameterModel::kRandomWalk) {
      const auto& w = layout_.walks()[layout_.walk_of(entry.sensor)];
      for (int i = 0; i < type.dim; ++i) y[i] -= s_hat[w.offset + i];
    } else if (b.bias_model == ParameterModel::kConstant) {
      const double* bias = b.bias(0);
      const int c = layout_.correction_of(entry.sensor);
      for (int i = 0; i < type.dim; ++i) {
        y[i] -= bias[i] + (c >= 0 ? s_hat[c + i] : 0.0);
      }
    }
    SensorContext context;
    context.position[0] = spec.position[0];
    context.position[1] = spec.position[1];
    Eigen::Vector2d p;
    if (!type.invert_position(y, context, p.data()) || !p.allFinite()) continue;
    if (linearized) {
      if (Expected(r_.segment(row_at, me), J_.middleRows(row_at, me), P)) {
        continue;
      }
    } else {
      row_r_.resize(me);
      row_J_.resize(me, layout_.dim());
      if (layout_.EvaluateRow(entry, s_hat, row_r_.data(), row_J_) &&
          Expected(Eigen::Map<const Eigen::VectorXd>(row_r_.data(), me), row_J_,
                   P)) {
        continue;
      }
    }
    Eigen::VectorXd start = s_hat;
    start.head<2>() = p;
    starts.push_back(start);
  }
  return starts;
}

bool FilterUpdate::Expected(const Eigen::Ref<const Eigen::VectorXd>& nu,
                            const Eigen::Ref<const Eigen::MatrixXd>& J,
                            const Eigen::MatrixXd& P) {
  if (!FactorInnovation(J, P)) return false;
  nu_ = nu;
  SolveInnovation(nu_.data(), 1);
  const double d2 = nu.dot(nu_);
  return d2 <= kStartDistance * kStartDistance;
}

bool FilterUpdate::Linear(int row, const Eigen::VectorXd& s,
                          const Eigen::MatrixXd& P, const double* r_at_s,
                          const Eigen::Ref<const Eigen::MatrixXd>& J) {
  const MeasurementEntry& entry = graph_.measurements[row];
  const int n = layout_.n();
  // The row's inputs in s: the state, its interval start, its walk.
  std::vector<int>& inputs = inputs_;
  inputs.clear();
  for (int i = 0; i < n; ++i) inputs.push_back(i);
  if (entry.prev_state >= 0) {
    const int c = layout_.clone_of(entry.sensor);
    for (int i = 0; i < n; ++i) inputs.push_back(c + i);
  }
  const int w = layout_.walk_of(entry.sensor);
  if (w >= 0) {
    const auto& walk = layout_.walks()[w];
    for (int i = 0; i < walk.size; ++i) inputs.push_back(walk.offset + i);
  }
  const int c = layout_.correction_of(entry.sensor);
  if (c >= 0) {
    const int size = graph_.sensors[entry.sensor].bias_dim;
    for (int i = 0; i < size; ++i) inputs.push_back(c + i);
  }
  const int k = static_cast<int>(inputs.size());
  // L L^T = P(inputs, inputs), by pivoted Cholesky: the inputs may be
  // (nearly) dependent (a clone is a copy of the state), so the largest
  // remaining diagonal leads, and what is left below rounding is zero.
  // Plain loops, as in FactorInnovation.
  std::vector<double>& a = sub_;  // the Schur complement, permuted
  std::vector<double>& lp = l_;   // L, rows permuted
  std::vector<int>& perm = perm_;
  a.resize(static_cast<size_t>(k) * k);
  lp.assign(static_cast<size_t>(k) * k, 0.0);
  perm.resize(k);
  for (int i = 0; i < k; ++i) {
    perm[i] = inputs[i];
    for (int c = 0; c < k; ++c) a[i + c * k] = P(inputs[i], inputs[c]);
  }
  for (int c = 0; c < k; ++c) {
    int pivot = c;
    for (int i = c + 1; i < k; ++i) {
      if (a[i + i * k] > a[pivot + pivot * k]) pivot = i;
    }
    if (pivot != c) {
      std::swap(perm[c], perm[pivot]);
      for (int x = 0; x < k; ++x) std::swap(a[c + x * k], a[pivot + x * k]);
      for (int x = 0; x < k; ++x) std::swap(a[x + c * k], a[x + pivot * k]);
      for (int x = 0; x < c; ++x) std::swap(lp[c + x * k], lp[pivot + x * k]);
    }
    const double diag = a[c + c * k];
    if (!std::isfinite(diag)) return false;
    if (!(diag > 0.0)) break;  // the rest of a is zero
    const double root = std::sqrt(diag);
    lp[c + c * k] = root;
    for (int i = c + 1; i < k; ++i) lp[i + c * k] = a[i + c * k] / root;
    for (int x = c + 1; x < k; ++x) {
      for (int i = x; i < k; ++i) {
        a[i + x * k] -= lp[i + c * k] * lp[x + c * k];
        a[x + i * k] = a[i + x * k];
      }
    }
  }
  const int me = graph_.problem->residual(entry.residual).cost->num_residuals();
  // JL = J(:, perm) Lp: the row's response along each column of L.
  std::vector<double>& jl = jl_;
  jl.assign(static_cast<size_t>(me) * k, 0.0);
  for (int c = 0; c < k; ++c) {
    for (int b = c; b < k; ++b) {
      const double v = lp[b + c * k];
      if (v == 0.0) continue;
      for (int i = 0; i < me; ++i) jl[i + c * me] += J(i, perm[b]) * v;
    }
  }
  const SensorTypeInfo& type = *graph_.setup->sensors[entry.sensor].type;
  std::vector<double>& delta = delta_;
  std::vector<double>& jl_u = jl_u_;
  delta.resize(k);
  jl_u.resize(me);
  r1_.resize(me);
  // The linearisation error at s + sign * L u, for L u = delta and
  // J L u = jl_u.
  auto error = [&](double sign) {
    moved_ = s;
    for (int b = 0; b < k; ++b) moved_[perm[b]] += sign * delta[b];
    if (!layout_.EvaluateRow(entry, moved_, r1_.data())) {
      return std::numeric_limits<double>::infinity();
    }
    double worst = 0.0;
    for (int i = 0; i < me; ++i) {
      double e = r1_[i] - r_at_s[i] - sign * jl_u[i];
      if (type.is_angle[i]) e = WrapAngle(e);
      if (!(std::abs(e) <= worst)) worst = std::abs(e);
    }
    return worst;
  };
  // The screen: u = [1, ..., 1] / sqrt(k).
  const double unit = 1.0 / std::sqrt(k);
  for (int b = 0; b < k; ++b) {
    double v = 0.0;
    for (int c = 0; c <= b; ++c) v += lp[b + c * k];
    delta[b] = unit * v;
  }
  for (int i = 0; i < me; ++i) {
    double v = 0.0;
    for (int c = 0; c < k; ++c) v += jl[i + c * me];
    jl_u[i] = unit * v;
  }
  if (std::max(error(1.0), error(-1.0)) < kScreen) return true;
  // Each axis: u = e_c.
  for (int c = 0; c < k; ++c) {
    for (int b = 0; b < k; ++b) delta[b] = lp[b + c * k];
    for (int i = 0; i < me; ++i) jl_u[i] = jl[i + c * me];
    // (A NaN holds the row back.)
    if (!(std::max(error(1.0), error(-1.0)) <= kMaxLinearizationError)) {
      return false;
    }
  }
  return true;
}

void FilterUpdate::Update(const std::vector<int>& rows, Eigen::VectorXd* s,
                          Eigen::MatrixXd* P, Result* result) {
  result->used.clear();
  result->held_back.clear();
  const int ds = layout_.s_dim();
  const Eigen::VectorXd& s_hat = s_hat_ = *s;
  const Eigen::MatrixXd& P_hat = P_hat_ = *P;
  pss_ldlt_.compute(P_hat.topLeftCorner(ds, ds));
  std::vector<int>& use = use_;
  use = rows;
  for (int round = 0; round < 4 && !use.empty(); ++round) {
    // The best of the starts. The rows at the prediction serve both the
    // start test and the first iterate from the prediction.
    const bool at_hat = Linearize(use, s_hat);
    std::vector<Eigen::VectorXd> starts =
        PositionStarts(use, s_hat, P_hat, at_hat);
    Eigen::VectorXd& best = best_;
    best = s_hat;
    double best_merit = Iterate(use, s_hat, P_hat, at_hat, &best);
    bool linearized_at_best = linearized_at_result_;
    for (Eigen::VectorXd& start : starts) {
      const double merit = Iterate(use, s_hat, P_hat, false, &start);
      if (merit < best_merit) {
        best_merit = merit;
        best = start;
        linearized_at_best = linearized_at_result_;
      } else {
        linearized_at_best = false;
      }
    }
    // The covariance with the Schmidt gain at the solution (Joseph form),
    //   K = P J^T S^-1,  P+ = (I - K J) P (I - K J)^T + K K^T.
    if (!linearized_at_best && !Linearize(use, best)) break;
    if (!FactorInnovation(J_, P_hat)) break;
    SolveInnovation(JP_.data(), static_cast<int>(JP_.cols()));  // K^T
    IKJ_.noalias() = -JP_.transpose() * J_;
    IKJ_.diagonal().array() += 1.0;
    IKJP_.noalias() = IKJ_ * P_hat;
    P_post_.noalias() = IKJP_ * IKJ_.transpose();
    P_post_.noalias() += JP_.transpose() * JP_;
    if (!best.allFinite() || !P_post_.allFinite()) break;
    keep_.clear();
    drop_.clear();
    int at = 0;
    for (int e : use) {
      const int me = graph_.problem->residual(graph_.measurements[e].residual)
                         .cost->num_residuals();
      const bool linear =
          Linear(e, best, P_post_, r_.data() + at, J_.middleRows(at, me));
      (linear ? keep_ : drop_).push_back(e);
      at += me;
    }
    if (drop_.empty()) {
      *s = best;
      *P = 0.5 * (P_post_ + P_post_.transpose());
      result->used = use;
      return;
    }
    result->held_back.insert(result->held_back.end(), drop_.begin(),
                             drop_.end());
    use.swap(keep_);
  }
  // Nothing usable: the prediction stands.
  *s = s_hat;
  *P = P_hat;
  result->held_back = rows;
  result->used.clear();
}

}  // namespace fgs
