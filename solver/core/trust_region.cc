#include "solver/core/trust_region.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "Eigen/Cholesky"
#include "glog/logging.h"

namespace fgs {
namespace {

// The gain ratio a step must reach to be taken, and the one that shows the
// quadratic model exact over the step's length.
constexpr double kMinGainRatio = 1e-3;
constexpr double kExactGainRatio = 0.99;
// An accepted damped step that was predicted to gain at most this
// fraction of the cost ends the damping as an exact one does.
constexpr double kNearOptimum = 1e-6;
// A Gauss-Newton step that gains less than this falls back to damping.
constexpr double kPoorGainRatio = 0.25;
constexpr double kMaxDamping = 1e16;
// Below this the damping is no damping.
constexpr double kMinDamping = 1e-12;
// The most a step's true curvature may lengthen it.
constexpr double kMaxStepScale = 4.0;
// The largest 2 |D a| / |D dx| of a geodesic acceleration a that is used
// (Transtrum and Sethna's 0.75).
constexpr double kMaxAcceleration = 0.75;
// |r_vv| / |J v| below which the step is taken as straight.
constexpr double kStraight = 1e-3;
// Rounds of holding the state-dependent noise at the solution.
constexpr int kMaxNoiseRounds = 20;

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.4g", v);
  return buf;
}

}  // namespace

Status Minimize(LeastSquares* problem, const Ordering& ordering,
                const TrustRegionOptions& options, TrustRegionSummary* summary,
                std::unique_ptr<BlockQr>* factorization) {
  LeastSquares& p = *problem;
  *summary = TrustRegionSummary();
  if (factorization != nullptr) factorization->reset();
  const int dim = ordering.dim();
  // The columns' scale D (the largest column norm of J seen): the damping
  // rows are sqrt(lambda) D.
  Eigen::VectorXd scale = Eigen::VectorXd::Zero(dim);
  auto qr = std::make_unique<BlockQr>(ordering.sizes(), ordering.partition());
  double cost = 0.0;
  bool has_noise = false;
  for (int i = 0; i < p.num_residual_blocks() && !has_noise; ++i) {
    has_noise = p.residual(i).noise != nullptr && p.residual(i).active;
  }
  const Exchange* exchange = ordering.exchange();
  has_noise = FirstRankWith(exchange, has_noise) >= 0;  // any rank's
  auto hold_noise = [&]() -> Status {
    int failed = -1;
    Status s;
    if (!p.HoldNoiseAtCurrentPoint(&failed)) {
      s = p.Fault(failed, "its noise cannot be evaluated at the estimate");
    }
    return AgreeOnStatus(exchange, s);
  };
  bool undamped_current = false;  // qr holds an undamped factorisation
  auto relinearize = [&]() -> Status {
    undamped_current = false;
    qr->Clear();
    const EvaluationFault f = Linearize(p, ordering, qr.get(), &cost);
    if (f.failed()) return FaultStatus(p, ordering, f);
    ++summary->linearizations;
    scale = scale.cwiseMax(qr->ColumnNorms2().cwiseSqrt());
    return Status::Ok();
  };
  FGS_RETURN_IF_ERROR(hold_noise());
  FGS_RETURN_IF_ERROR(relinearize());
  summary->initial_cost = cost;
  double lambda = options.initial_damping;
  double lambda_keep = lambda;  // to fall back to from Gauss-Newton
  double nu = 2.0;
  // Gauss-Newton steps are tried until one fails; from then on the damping
  // only shrinks gradually (a direction the data hardly determine, such as
  // a heading at rest, makes them wild).
  bool gauss_newton = true;
  bool testing = false;  // an undamped factorisation only to test convergence
  int noise_rounds = 0;
  bool noise_settled = !has_noise;
  int held_at_iteration = -1;  // the iteration count when last held
  std::vector<double> saved;
  Eigen::VectorXd previous_step;  // the last accepted step
  auto report = [&](double damping_used, bool accepted) {
    if (!options.callback) return;
    TrustRegionOptions::Iteration it;
    it.iteration = summary->iterations;
    it.cost = cost;
    it.decrement = summary->decrement;
    it.damping = damping_used;
    it.accepted = accepted;
    options.callback(it);
  };
  for (;;) {
    if (summary->iterations >= options.max_iterations) {
      summary->termination = TrustRegionSummary::Termination::kMaxIterations;
      summary->message =
          "did not converge in " + std::to_string(options.max_iterations) +
          " iterations (Newton decrement " + Num(summary->decrement) + ")";
      break;
    }
    ++summary->iterations;
    const bool damped = lambda > 0.0;
    int bad_block = -1, bad_component = 0;
    undamped_current = false;
    if (!qr->Factorize(damped ? scale.data() : nullptr, &bad_block,
                       &bad_component, std::sqrt(lambda))) {
      summary->undetermined_component = bad_component;
      return UndeterminedStatus(p, ordering, *qr, bad_block, bad_component,
                                &summary->undetermined_block);
    }
    const double z2 = qr->SquaredZ();
    Eigen::VectorXd dx = qr->Step();
    if (!damped) {
      undamped_current = true;
      summary->decrement = std::sqrt(z2);
      if (summary->decrement <= options.decrement_tolerance ||
          0.5 * z2 <= options.relative_tolerance * cost) {
        // Converged. The last Gauss-Newton step is taken unless it raises
        // the cost beyond rounding. Nothing reads the rows again (another
        // round relinearises; the covariances read R): they go first.
        qr->ReleaseRows();
        saved = SaveValues(p, ordering);
        ApplyStep(dx, p, ordering);
        double trial = 0.0;
        const EvaluationFault f = EvaluateCost(p, ordering, &trial);
        if (!f.failed() && trial <= cost + 1e-14 * std::max(1.0, cost)) {
          cost = trial;
        } else {
          RestoreValues(saved, p, ordering);
        }
        // Converged at the first test after the noise was held at the
        // last solution: the point is a fixed point of holding it, to the
        // same tolerance.
        if (!noise_settled && summary->iterations == held_at_iteration + 1) {
          noise_settled = true;
        }
        if (!noise_settled) {
          // Converged with the noise held where it was: hold it here, and
          // go on until the solution with it held here is this point.
          FGS_RETURN_IF_ERROR(hold_noise());
          FGS_RETURN_IF_ERROR(relinearize());
          held_at_iteration = summary->iterations;
          lambda = 0.0;  // the next iteration tests convergence first
          if (++noise_rounds > kMaxNoiseRounds) {
            summary->termination = TrustRegionSummary::Termination::kNoiseDrift;
            summary->message =
                "did not settle: the solution with the state-dependent noise "
                "held at it still moved after " +
                std::to_string(kMaxNoiseRounds) + " rounds";
            break;
          }
          continue;
        }
        summary->termination = TrustRegionSummary::Termination::kConverged;
        summary->message =
            "converged (Newton decrement " + Num(summary->decrement) + ")";
        report(0.0, true);
        break;
      }
      if (testing && !gauss_newton) {
        // Only a test of convergence: back to damped steps, less damped
        // (the damped step had become negligible).
        testing = false;
        lambda = lambda_keep / 10.0;
        continue;
      }
    }
    double predicted = 0.5 * z2;
    if (damped) predicted += 0.5 * lambda * ordering.SquaredNorm(dx, scale);
    if (damped && predicted <= options.relative_tolerance * cost) {
      // The damped step cannot lower the cost measurably: judge the point
      // by the undamped system (no new linearisation).
      lambda_keep = lambda;
      lambda = 0.0;
      testing = true;
      continue;
    }
    testing = false;
    // Finite on every rank (a step too long to square is no step either).
    const bool finite = std::isfinite(ordering.SquaredNorm(dx));
    // The step taken is v, the (damped) Gauss-Newton step, corrected for
    // the residuals' own curvature, r_vv = their second derivative along v
    // (by differences), in one of two ways (docs/solver.md, "Geodesic
    // acceleration"):
    //
    // The geodesic path x + t v + t^2 a / 2, with v's acceleration
    //   (J^T J + lambda D^2) a = -J^T r_vv
    // from the same factorisation (Transtrum and Sethna), where it is small
    // against the step: 2 t |D a| <= 0.75 |D v| at the t taken. Where a few
    // states are strongly nonlinear (a ct heading near zero speed) it bends
    // the step there and leaves the rest at its length.
    //
    // Else the straight line t v.
    //
    // Either way t is the minimum of the cost's quadratic along it, with
    // the curvature |J v|^2 + r^T r_vv (straight) or |J v|^2 + r^T (r_vv +
    // J a) (path): where the residuals are not small against their
    // curvature (a calibration still far off) the Gauss-Newton model's is
    // off by a factor, and its steps converge only linearly. A damped step
    // is only shortened (t <= 1: the damping bounds its length), an undamped
    // one lengthened at most 4 times. An undamped step is taken instead at
    // the minimum of the quadratic over t and the previous accepted step p,
    // x + (path or line at t) + s p, when that predicts more: where the
    // neglected second-order term makes Gauss-Newton zig-zag (a
    // large-residual calibration), p carries the direction it keeps
    // missing, as in a conjugate-gradient method. The predicted decrease is
    // that of the quadratic at the step taken.
    double t = 1.0;
    double s_prev = 0.0;  // the previous step's share
    bool path = false;
    Eigen::VectorXd accel;  // a
    if (finite) {
      double slope = 0.0, gn = 0.0, second = 0.0, rvv2 = 0.0;
      std::vector<Eigen::VectorXd> r_vv;
      if (CurvatureAlong(p, ordering, *qr, dx, &slope, &gn, &second, &r_vv,
                         &rvv2)) {
        double curvature = gn + second;
        double t_max = damped ? 1.0 : kMaxStepScale;
        // Where the residuals hardly bend along v (|r_vv| below 1e-3 of
        // |J v|) the path is the line: no acceleration is solved for.
        double t_path = 0.0;
        if (rvv2 > kStraight * kStraight * gn) {
          accel = -qr->SolveNormalOfRows(r_vv);
          const double v2 = ordering.SquaredNorm(dx, scale);
          const double a2 = ordering.SquaredNorm(accel, scale);
          t_path =
              std::min(t_max, kMaxAcceleration / (2.0 * std::sqrt(a2 / v2)));
        }
        if (std::isfinite(t_path) && t_path >= 1.0) {
          path = true;
          t_max = t_path;
          curvature += SlopeAlong(ordering, *qr, accel);
        }
        if (curvature > 0.0 && slope < 0.0) {
          t = std::min(-slope / curvature, t_max);
          predicted = -t * slope - 0.5 * t * t * curvature;
        }
        if (!damped && previous_step.size() == dx.size() &&
            std::isfinite(curvature)) {
          // The cross term from the straight-line curvatures along v, p
          // and v + p (the path's second-order term is v's alone).
          double s2 = 0.0, gn2 = 0.0, second2 = 0.0;
          double s12 = 0.0, gn12 = 0.0, second12 = 0.0;
          const Eigen::VectorXd both = dx + previous_step;
          if (CurvatureAlong(p, ordering, *qr, previous_step, &s2, &gn2,
                             &second2) &&
              CurvatureAlong(p, ordering, *qr, both, &s12, &gn12, &second12)) {
            Eigen::Matrix2d c;
            c(0, 0) = curvature;
            c(1, 1) = gn2 + second2;
            c(0, 1) = c(1, 0) =
                0.5 * (gn12 + second12 - (gn + second) - c(1, 1));
            const Eigen::Vector2d g(slope, s2);
            const Eigen::LLT<Eigen::Matrix2d> llt(c);
            if (llt.info() == Eigen::Success) {
              const Eigen::Vector2d ts = -llt.solve(g);
              const double plane = -0.5 * g.dot(ts);
              if (ts.allFinite() && plane > predicted &&
                  std::abs(ts[0]) <= t_max) {
                t = ts[0];
                s_prev = ts[1];
                predicted = plane;
              }
            }
          }
        }
      }
    }
    if (path) {
      dx = t * dx + (0.5 * t * t) * accel;
    } else {
      dx *= t;
    }
    if (s_prev != 0.0) dx += s_prev * previous_step;
    saved = SaveValues(p, ordering);
    double rho = -std::numeric_limits<double>::infinity();
    double trial = 0.0;
    if (finite && predicted > 0.0) {
      ApplyStep(dx, p, ordering);
      const EvaluationFault f = EvaluateCost(p, ordering, &trial);
      if (!f.failed() && std::isfinite(trial)) {
        rho = (cost - trial) / predicted;
      }
    }
    VLOG(1) << "iteration " << summary->iterations << ": cost " << cost
            << ", trial " << trial << ", predicted " << predicted
            << ", gain ratio " << rho << ", damping " << lambda
            << ", step scale " << t << ", previous step " << s_prev
            << (path ? ", geodesic" : "");
    if (rho >= kMinGainRatio) {
      cost = trial;
      previous_step = dx;
      if (!damped) {
        if (rho < kPoorGainRatio) lambda = lambda_keep;
      } else {
        lambda_keep = lambda;  // the last damping whose step was taken
        if (rho > kExactGainRatio || predicted <= kNearOptimum * cost) {
          // The model is exact over the step, or the step gained so little
          // of the cost that the model's error over it cannot matter (a
          // start at the optimum but for rounding): trust it much further.
          // An undamped step is still tested on the true cost.
          lambda = gauss_newton ? 0.0 : lambda / 10.0;
        } else {
          lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
        }
        if (lambda < kMinDamping) lambda = 0.0;
        nu = 2.0;
      }
      report(damped ? lambda : 0.0, true);
      FGS_RETURN_IF_ERROR(relinearize());
      continue;
    }
    RestoreValues(saved, p, ordering);
    ++summary->rejected;
    report(lambda, false);
    if (!damped) {
      gauss_newton = false;
      lambda = std::max(lambda_keep, kMinDamping);
      nu = 2.0;
    } else {
      lambda *= nu;
      nu *= 2.0;
    }
    if (lambda > kMaxDamping) {
      summary->termination = TrustRegionSummary::Termination::kCollapsed;
      summary->message =
          "found no step that lowers the cost: the trust region collapsed "
          "after " +
          std::to_string(summary->iterations) + " iterations";
      break;
    }
  }
  summary->final_cost = cost;
  if (factorization != nullptr && undamped_current) {
    *factorization = std::move(qr);
  }
  return Status::Ok();
}

}  // namespace fgs
