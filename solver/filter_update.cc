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
    nu_.noalias() = -r_;
    nu_.noalias() -= J_.leftCols(ds) * step_;
    JP_.noalias() = J_ * P;
    S_.noalias() = JP_ * J_.transpose();
    S_.diagonal().array() += 1.0;
    llt_.compute(S_);
    if (llt_.info() != Eigen::Success) break;
    llt_.solveInPlace(nu_);
    next_ = s_hat;
    next_.noalias() += JP_.leftCols(ds).transpose() * nu_;
    Wrap(&next_);
    Difference(next_, *s, &step_);
    // A rise of rounding size is no rise: the merit's prior term is a
    // solve with P_ss, whose condition number small process noises make
    // large, and the exact Kalman step of a linear update must pass.
    const double slack = 1e-9 * (1.0 + merit);
    // The step's squared length in the posterior's scale.
    prior_solved_ = step_;
    pss_ldlt_.solveInPlace(prior_solved_);
    const double moved =
        step_.dot(prior_solved_) + (J_.leftCols(ds) * step_).squaredNorm();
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
  JP_.noalias() = J * P;
  S_.noalias() = JP_ * J.transpose();
  S_.diagonal().array() += 1.0;
  llt_.compute(S_);
  if (llt_.info() != Eigen::Success) return false;
  nu_ = nu;
  llt_.solveInPlace(nu_);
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
  Eigen::MatrixXd& sub = sub_;
  sub.resize(k, k);
  for (int a = 0; a < k; ++a) {
    for (int b = 0; b < k; ++b) sub(a, b) = P(inputs[a], inputs[b]);
  }
  // L L^T = sub, by the pivoted LDL^T factorisation, sub = Pi^T U D U^T Pi
  // and L = Pi^T U D^1/2; sub may be near singular, so D is clamped at 0.
  sub_ldlt_.compute(sub);
  if (sub_ldlt_.info() != Eigen::Success) return false;
  Eigen::MatrixXd& L = L_;
  sub = sub_ldlt_.matrixL();
  sub = sub * sub_ldlt_.vectorD().cwiseMax(0.0).cwiseSqrt().asDiagonal();
  L = sub_ldlt_.transpositionsP().transpose() * sub;
  const int me = graph_.problem->residual(entry.residual).cost->num_residuals();
  const Eigen::Map<const Eigen::VectorXd> r0(r_at_s, me);
  r1_.resize(me);
  Eigen::MatrixXd& JL = JL_;
  JL.resize(me, k);
  for (int a = 0; a < k; ++a) {
    JL.col(a).setZero();
    for (int b = 0; b < k; ++b) JL.col(a) += J.col(inputs[b]) * L(b, a);
  }
  const SensorTypeInfo& type = *graph_.setup->sensors[entry.sensor].type;
  // The error of the linearisation at s + sign * L u.
  auto error = [&](const Eigen::VectorXd& u, double sign) {
    moved_ = s;
    delta_.noalias() = L * u;
    for (int a = 0; a < k; ++a) moved_[inputs[a]] += sign * delta_[a];
    if (!layout_.EvaluateRow(entry, moved_, r1_.data())) {
      return std::numeric_limits<double>::infinity();
    }
    error_ = r1_ - r0;
    error_.noalias() -= sign * (JL * u);
    for (int i = 0; i < me; ++i) {
      if (type.is_angle[i]) error_[i] = WrapAngle(error_[i]);
    }
    return error_.lpNorm<Eigen::Infinity>();
  };
  u_.setConstant(k, 1.0 / std::sqrt(k));
  if (std::max(error(u_, 1.0), error(u_, -1.0)) < kScreen) return true;
  for (int a = 0; a < k; ++a) {
    u_.setZero();
    u_[a] = 1.0;
    if (std::max(error(u_, 1.0), error(u_, -1.0)) > kMaxLinearizationError) {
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
    JP_.noalias() = J_ * P_hat;
    S_.noalias() = JP_ * J_.transpose();
    S_.diagonal().array() += 1.0;
    llt_.compute(S_);
    if (llt_.info() != Eigen::Success) break;
    llt_.solveInPlace(JP_);  // S^-1 J P = K^T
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
