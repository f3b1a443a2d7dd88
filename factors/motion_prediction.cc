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
template <class Step, class X>
bool Negligible(const Step& step, const X& x) {
  for (int i = 0; i < x.size(); ++i) {
    if (!(std::abs(step[i]) <= 1e-12 * (1.0 + std::abs(x[i])))) return false;
  }
  return true;
}

// PredictMotion over storage of a fixed size (the registered models' 4 and
// 5, where Eigen's small kernels replace its dynamic-size dispatch, which
// costs more than the arithmetic here) or the dynamic scratch.
template <class Scratch>
bool Predict(ceres::CostFunction* motion, const MotionModelInfo& model,
             const double* x_a, double dt, Scratch* scratch,
             MotionPrediction* out) {
  const int n = model.dim;
  auto& r = scratch->r;
  auto& step = scratch->step;
  auto& a = scratch->a;
  auto& b = scratch->b;
  auto& lu = scratch->lu;
  out->x.resize(n);
  model.propagate(x_a, dt, out->x.data());
  auto* noise = dynamic_cast<StateDependentNoise*>(motion);
  r.resize(n);
  a.resize(n, n);
  b.resize(n, n);
  const double* p[] = {x_a, out->x.data()};
  // Both Jacobians at every evaluation: where the propagation is already
  // the solution (a linear model), the first one is also the last.
  auto evaluate = [&]() {
    if (noise != nullptr && !noise->SetNoiseReference(p)) return false;
    double* j[] = {a.data(), b.data()};
    return motion->Evaluate(p, r.data(), j) && r.allFinite() && b.allFinite() &&
           a.allFinite();
  };
  bool converged = false;
  bool evaluated_at_x = false;
  for (int it = 0; it < 10; ++it) {
    if (!evaluate()) return false;
    evaluated_at_x = true;
    if (r.norm() <= 1e-9) {
      converged = true;
      break;
    }
    lu.compute(b);
    step = lu.solve(r);
    if (!step.allFinite()) return false;
    out->x -= step;
    evaluated_at_x = false;
    if (Negligible(step, out->x)) {
      converged = true;
      break;
    }
  }
  if (!evaluated_at_x && !evaluate()) return false;
  converged = converged || r.norm() <= 1e-9;
  lu.compute(b);
  auto& b_inv = scratch->b_inv;
  b_inv = lu.inverse();
  out->F.noalias() = -b_inv * a;
  out->Q.noalias() = b_inv * b_inv.transpose();
  for (int i = 0; i < n; ++i) {
    if (model.IsAngle(i)) out->x[i] = WrapAngle(out->x[i]);
  }
  return converged && out->F.allFinite() && out->Q.allFinite();
}

template <int N>
struct FixedScratch {
  using Matrix = Eigen::Matrix<double, N, N, Eigen::RowMajor>;
  Eigen::Matrix<double, N, 1> r, step;
  Matrix a, b, b_inv;
  Eigen::PartialPivLU<Matrix> lu;
};

template <int N>
bool PredictFixed(ceres::CostFunction* motion, const MotionModelInfo& model,
                  const double* x_a, double dt, MotionPrediction* out) {
  FixedScratch<N> scratch;
  return Predict(motion, model, x_a, dt, &scratch, out);
}

}  // namespace

bool PredictMotion(ceres::CostFunction* motion, const MotionModelInfo& model,
                   const double* x_a, double dt, MotionPrediction* out) {
  switch (model.dim) {
    case 4:
      return PredictFixed<4>(motion, model, x_a, dt, out);
    case 5:
      return PredictFixed<5>(motion, model, x_a, dt, out);
    default: {
      return Predict(motion, model, x_a, dt, &out->scratch, out);
    }
  }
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
