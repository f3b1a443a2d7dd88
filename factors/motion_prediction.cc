#include "factors/motion_prediction.h"

#include <cmath>

#include "Eigen/LU"
#include "factors/angles.h"
#include "factors/state_dependent_noise.h"

namespace fgs {
namespace {

// A Newton step below the rounding of the state it moves: the residual is
// as small as double precision makes it. (A stiff whitening, such as a ct
// factor's lateral one at 1e5 per metre, turns a position's rounding at a
// few hundred metres into a whitened residual above any fixed tolerance.)
bool Negligible(const Eigen::VectorXd& step, const Eigen::VectorXd& x) {
  for (int i = 0; i < x.size(); ++i) {
    if (!(std::abs(step[i]) <= 1e-12 * (1.0 + std::abs(x[i])))) return false;
  }
  return true;
}

}  // namespace

bool PredictMotion(ceres::CostFunction* motion, const MotionModelInfo& model,
                   const double* x_a, double dt, MotionPrediction* out) {
  const int n = model.dim;
  MotionPrediction::Scratch& s = out->scratch;
  out->x.resize(n);
  model.propagate(x_a, dt, out->x.data());
  auto* noise = dynamic_cast<StateDependentNoise*>(motion);
  s.r.resize(n);
  s.a.resize(n, n);
  s.b.resize(n, n);
  const double* p[] = {x_a, out->x.data()};
  // Both Jacobians at every evaluation: where the propagation is already
  // the solution (a linear model), the first one is also the last.
  auto evaluate = [&]() {
    if (noise != nullptr && !noise->SetNoiseReference(p)) return false;
    double* j[] = {s.a.data(), s.b.data()};
    return motion->Evaluate(p, s.r.data(), j) && s.r.allFinite() &&
           s.b.allFinite() && s.a.allFinite();
  };
  bool converged = false;
  bool evaluated_at_x = false;
  for (int it = 0; it < 10; ++it) {
    if (!evaluate()) return false;
    evaluated_at_x = true;
    if (s.r.norm() <= 1e-9) {
      converged = true;
      break;
    }
    s.lu.compute(s.b);
    s.step = s.lu.solve(s.r);
    if (!s.step.allFinite()) return false;
    out->x -= s.step;
    evaluated_at_x = false;
    if (Negligible(s.step, out->x)) {
      converged = true;
      break;
    }
  }
  if (!evaluated_at_x && !evaluate()) return false;
  converged = converged || s.r.norm() <= 1e-9;
  s.lu.compute(s.b);
  s.b_inv = s.lu.inverse();
  out->F.noalias() = -s.b_inv * s.a;
  out->Q.noalias() = s.b_inv * s.b_inv.transpose();
  for (int i = 0; i < n; ++i) {
    if (model.IsAngle(i)) out->x[i] = WrapAngle(out->x[i]);
  }
  return converged && out->F.allFinite() && out->Q.allFinite();
}

bool SolveMotionEnd(const ceres::CostFunction& motion, int n,
                    const double* held, bool later, double* end) {
  using RowMajor =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::Map<Eigen::VectorXd> x(end, n);
  const Eigen::VectorXd start = x;
  const int m = motion.num_residuals();
  Eigen::VectorXd r(m);
  RowMajor jac(m, n);
  const double* p[] = {later ? held : end, later ? end : held};
  double* j[] = {later ? nullptr : jac.data(), later ? jac.data() : nullptr};
  for (int it = 0; it < 10; ++it) {
    if (!motion.Evaluate(p, r.data(), j) || !r.allFinite() ||
        !jac.allFinite()) {
      break;
    }
    if (r.norm() <= 1e-9) return true;
    const Eigen::VectorXd step = jac.fullPivLu().solve(r);
    if (!step.allFinite()) break;
    x -= step;
    if (Negligible(step, x) && motion.Evaluate(p, r.data(), nullptr) &&
        r.allFinite()) {
      return true;
    }
  }
  if (motion.Evaluate(p, r.data(), nullptr) && r.allFinite() &&
      r.norm() <= 1e-9) {
    return true;
  }
  x = start;
  return false;
}

}  // namespace fgs
