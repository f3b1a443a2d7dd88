// The motion factors: cv (exact discrete white-noise acceleration) and ct
// (coordinated turn, whitened as a product of conditionals, see
// factors/ct_motion_factor.h).
//
// Every Jacobian is checked against central differences, and the whitening
// against the process itself: for cv, |r|^2 = (x_b - F x_a)^T Q^-1 (x_b - F
// x_a); for ct, x_b is drawn by a fine Euler-Maruyama simulation of the
// continuous process and the whitened residual must have mean 0 and
// covariance I. The ct cost (CtMotionCost) holds its position whitening at
// a reference point (factors/state_dependent_noise.h): its Jacobian is that
// of the residual with the whitening held, and without a reference the
// whitening is taken at the point of evaluation.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <ostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "Eigen/Eigenvalues"
#include "Eigen/LU"
#include "ceres/autodiff_cost_function.h"
#include "ceres/cost_function.h"
#include "factors/angles.h"
#include "factors/ct_motion_factor.h"
#include "factors/cv_motion_factor.h"
#include "factors/state_dependent_noise.h"
#include "gtest/gtest.h"

namespace fgs {
namespace {

// Evaluates a cost function; jacobians row-major, one per block.
bool Evaluate(const ceres::CostFunction& cost,
              const std::vector<std::vector<double>>& x, Eigen::VectorXd* r,
              std::vector<Eigen::MatrixXd>* jacobians) {
  const int m = cost.num_residuals();
  std::vector<const double*> params;
  for (const auto& b : x) params.push_back(b.data());
  r->resize(m);
  std::vector<std::vector<double>> storage;
  std::vector<double*> jac;
  if (jacobians != nullptr) {
    for (size_t i = 0; i < x.size(); ++i) {
      storage.emplace_back(m * x[i].size());
    }
    for (auto& s : storage) jac.push_back(s.data());
  }
  const bool ok = cost.Evaluate(params.data(), r->data(),
                                jacobians != nullptr ? jac.data() : nullptr);
  if (jacobians != nullptr) {
    jacobians->clear();
    for (size_t i = 0; i < x.size(); ++i) {
      const int n = static_cast<int>(x[i].size());
      jacobians->push_back(
          Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                         Eigen::RowMajor>>(storage[i].data(), m,
                                                           n));
    }
  }
  return ok;
}

// The autodiff Jacobian against central differences, entry by entry, to
// tol relative to the largest entry of its row (and at least tol absolute).
void ExpectJacobiansMatchNumeric(const ceres::CostFunction& cost,
                                 const std::vector<std::vector<double>>& x,
                                 double tol, const std::string& where) {
  SCOPED_TRACE(where);
  Eigen::VectorXd r;
  std::vector<Eigen::MatrixXd> jac;
  ASSERT_TRUE(Evaluate(cost, x, &r, &jac));
  ASSERT_TRUE(r.allFinite()) << r.transpose();
  for (size_t b = 0; b < x.size(); ++b) {
    ASSERT_TRUE(jac[b].allFinite()) << "block " << b << "\n" << jac[b];
    for (size_t c = 0; c < x[b].size(); ++c) {
      const double h = 1e-6 * std::max(1.0, std::abs(x[b][c]));
      std::vector<std::vector<double>> plus = x, minus = x;
      plus[b][c] += h;
      minus[b][c] -= h;
      Eigen::VectorXd rp, rm;
      ASSERT_TRUE(Evaluate(cost, plus, &rp, nullptr));
      ASSERT_TRUE(Evaluate(cost, minus, &rm, nullptr));
      const Eigen::VectorXd numeric = (rp - rm) / (2.0 * h);
      for (int i = 0; i < r.size(); ++i) {
        const double scale = std::max(1.0, jac[b].row(i).cwiseAbs().maxCoeff());
        EXPECT_NEAR(jac[b](i, c), numeric[i], tol * scale)
            << "d r" << i << " / d x" << b << "[" << c << "]";
      }
    }
  }
}

// ---------------------------------------------------------------- cv

TEST(CvMotionFactor, TransitionAndNoiseAreTheDesignFormulas) {
  const double dt = 0.7, q = 2.5;
  const Eigen::Matrix4d f = CvMotionFactor::Transition(dt);
  const Eigen::Matrix4d qm = CvMotionFactor::ProcessNoise(dt, q);
  Eigen::Matrix4d f_expected;
  f_expected << 1, 0, dt, 0, 0, 1, 0, dt, 0, 0, 1, 0, 0, 0, 0, 1;
  const double a = q * dt * dt * dt / 3, b = q * dt * dt / 2, c = q * dt;
  Eigen::Matrix4d q_expected;
  q_expected << a, 0, b, 0, 0, a, 0, b, b, 0, c, 0, 0, b, 0, c;
  EXPECT_EQ(f, f_expected);
  EXPECT_LT((qm - q_expected).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(CvMotionFactor, JacobianMatchesNumeric) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  for (double dt : {1e-3, 0.1, 1.0, 7.5}) {
    std::unique_ptr<ceres::CostFunction> cost(CvMotionFactor::Create(dt, 0.8));
    for (int trial = 0; trial < 3; ++trial) {
      std::vector<std::vector<double>> x(2, std::vector<double>(4));
      for (auto& b : x) {
        for (double& v : b) v = u(rng);
      }
      ExpectJacobiansMatchNumeric(*cost, x, 1e-6, "dt=" + std::to_string(dt));
    }
  }
}

TEST(CvMotionFactor, ResidualIsWhitenedByProcessNoise) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-5.0, 5.0);
  for (double dt : {1e-3, 0.05, 0.5, 3.0}) {
    for (double q : {0.01, 1.0, 40.0}) {
      std::unique_ptr<ceres::CostFunction> cost(CvMotionFactor::Create(dt, q));
      const Eigen::Matrix4d f = CvMotionFactor::Transition(dt);
      const Eigen::Matrix4d qm = CvMotionFactor::ProcessNoise(dt, q);
      for (int trial = 0; trial < 5; ++trial) {
        Eigen::Vector4d xa, xb;
        for (int i = 0; i < 4; ++i) {
          xa[i] = u(rng);
          xb[i] = u(rng);
        }
        const Eigen::Vector4d e = xb - f * xa;
        const double expected = e.dot(qm.llt().solve(e));
        Eigen::VectorXd r;
        ASSERT_TRUE(Evaluate(
            *cost, {{xa[0], xa[1], xa[2], xa[3]}, {xb[0], xb[1], xb[2], xb[3]}},
            &r, nullptr));
        EXPECT_NEAR(r.squaredNorm(), expected, 1e-9 * expected)
            << "dt=" << dt << " q=" << q;
      }
      // And the residual is linear: zero at x_b = F x_a.
      Eigen::Vector4d xa(1, -2, 3, 0.5);
      const Eigen::Vector4d xb = f * xa;
      Eigen::VectorXd r;
      ASSERT_TRUE(Evaluate(
          *cost, {{xa[0], xa[1], xa[2], xa[3]}, {xb[0], xb[1], xb[2], xb[3]}},
          &r, nullptr));
      EXPECT_LT(r.cwiseAbs().maxCoeff(), 1e-6);
    }
  }
}

// ---------------------------------------------------------------- ct

// The noise-free coordinated turn from x_a over dt (constant v and omega).
std::vector<double> CtPropagate(const std::vector<double>& xa, double dt) {
  const double v = xa[2], phi = xa[3], w = xa[4];
  std::vector<double> xb = xa;
  xb[3] = WrapAngle(phi + w * dt);
  if (std::abs(w) < 1e-12) {
    xb[0] += v * dt * std::cos(phi);
    xb[1] += v * dt * std::sin(phi);
  } else {
    xb[0] += v / w * (std::sin(phi + w * dt) - std::sin(phi));
    xb[1] += v / w * (std::cos(phi) - std::cos(phi + w * dt));
  }
  return xb;
}

std::vector<double> Perturb(std::vector<double> x, std::mt19937& rng,
                            double scale) {
  std::normal_distribution<double> n(0.0, scale);
  for (double& v : x) v += n(rng);
  x[3] = WrapAngle(x[3]);
  return x;
}

struct CtCase {
  std::string name;
  std::vector<double> xa;
  double dt;
};

// Holds the cost's position whitening at (xa, xb).
void HoldAt(CtMotionCost* cost, const std::vector<double>& xa,
            const std::vector<double>& xb) {
  const double* x[] = {xa.data(), xb.data()};
  ASSERT_TRUE(cost->SetNoiseReference(x));
}

// Starts of the ct Jacobian checks: turning, near the wrap, at rest,
// reversing, and short and long intervals.
const std::vector<CtCase>& CtJacobianCases() {
  static const std::vector<CtCase> cases = {
      {"moving", {1.0, 2.0, 5.0, 0.3, 0.2}, 0.5},
      {"heading near +pi", {-3.0, 4.0, 4.0, kPi - 0.01, 0.1}, 0.5},
      {"heading near -pi", {-3.0, 4.0, 4.0, -kPi + 0.01, -0.1}, 0.5},
      {"omega zero", {0.0, 0.0, 3.0, 1.0, 0.0}, 1.0},
      {"at rest", {5.0, 5.0, 0.0, -2.0, 0.0}, 0.2},
      {"reversing", {0.0, 1.0, -1.5, 0.5, 0.3}, 0.4},
      {"large turn rate", {2.0, -1.0, 10.0, 2.5, 3.0}, 0.5},
      {"short interval", {2.0, -1.0, 10.0, 2.5, 0.4}, 1e-3},
      {"long interval", {2.0, -1.0, 10.0, 2.5, 0.4}, 5.0},
  };
  return cases;
}

TEST(CtMotionFactor, JacobianMatchesNumeric) {
  std::mt19937 rng(5);
  for (const CtCase& c : CtJacobianCases()) {
    // The whitening held at the point itself (as the solver holds it at its
    // linearisation point), so that the differences see it constant.
    CtMotionCost cost(c.dt, 0.3, 0.02);
    const std::vector<double> xb = CtPropagate(c.xa, c.dt);
    // At the noise-free end point, and at perturbed ones.
    HoldAt(&cost, c.xa, xb);
    ExpectJacobiansMatchNumeric(cost, {c.xa, xb}, 2e-6, c.name + " exact");
    for (int trial = 0; trial < 3; ++trial) {
      const std::vector<double> a = Perturb(c.xa, rng, 0.05);
      const std::vector<double> b = Perturb(xb, rng, 0.05);
      HoldAt(&cost, a, b);
      ExpectJacobiansMatchNumeric(cost, {a, b}, 2e-6, c.name + " perturbed");
    }
  }
}

// CtMotionCost evaluates the functor in closed form; automatic
// differentiation of the functor's operator() is the reference, with the
// whitening held and with it taken at the point of evaluation.
TEST(CtMotionFactor, ClosedFormJacobianIsTheAutomaticOne) {
  std::mt19937 rng(17);
  for (const CtCase& c : CtJacobianCases()) {
    for (bool held : {true, false}) {
      CtMotionFactor::Whitening whitening;
      // The reference: the cost's closed form; the check: the autodiff of
      // the same functor, sharing the whitening.
      CtMotionFactor closed(c.dt, 0.3, 0.02, &whitening);
      ceres::AutoDiffCostFunction<CtMotionFactor, 5, 5, 5> autodiff(
          new CtMotionFactor(c.dt, 0.3, 0.02, &whitening));
      for (int trial = 0; trial < 4; ++trial) {
        std::vector<double> a = c.xa, b = CtPropagate(c.xa, c.dt);
        if (trial > 0) {
          a = Perturb(a, rng, 0.3);
          b = Perturb(b, rng, 0.3);
        }
        whitening.held = held;
        if (held) {
          ASSERT_TRUE(closed.PositionSqrtInformation(
              a.data(), b.data(), &whitening.sqrt_information));
          // Away from the reference, so that a held whitening that moved
          // with the point would show.
          a[0] += 0.1;
          b[3] += 0.05;
        }
        const std::string what = c.name + (held ? ", held" : ", not held") +
                                 ", trial " + std::to_string(trial);
        double r[5], ja[25], jb[25], r_ad[5], ja_ad[25], jb_ad[25];
        const double* x[] = {a.data(), b.data()};
        double* j_ad[] = {ja_ad, jb_ad};
        ASSERT_TRUE(closed.Evaluate(a.data(), b.data(), r, ja, jb)) << what;
        ASSERT_TRUE(autodiff.Evaluate(x, r_ad, j_ad)) << what;
        double scale = 1.0;
        for (int i = 0; i < 25; ++i) {
          scale = std::max({scale, std::abs(ja_ad[i]), std::abs(jb_ad[i])});
        }
        // A residual is a difference of terms as large as J x: near zero
        // (trial 0 propagates exactly) its rounding is of that size, and
        // the two forms round differently.
        double x_max = 0.0;
        for (int i = 0; i < 5; ++i) {
          x_max = std::max({x_max, std::abs(a[i]), std::abs(b[i])});
        }
        for (int i = 0; i < 5; ++i) {
          EXPECT_NEAR(r[i], r_ad[i],
                      1e-12 * (1.0 + std::abs(r_ad[i])) + 1e-15 * scale * x_max)
              << what << ", residual " << i;
        }
        for (int i = 0; i < 25; ++i) {
          EXPECT_NEAR(ja[i], ja_ad[i], 1e-12 * scale)
              << what << ", d r" << i / 5 << " / d xa" << i % 5;
          EXPECT_NEAR(jb[i], jb_ad[i], 1e-12 * scale)
              << what << ", d r" << i / 5 << " / d xb" << i % 5;
        }
        // The residual alone is the same residual.
        double r_only[5];
        ASSERT_TRUE(
            closed.Evaluate(a.data(), b.data(), r_only, nullptr, nullptr));
        for (int i = 0; i < 5; ++i) EXPECT_EQ(r_only[i], r[i]) << what;
      }
    }
  }
}

// The whitening held at a reference: at the reference the residual (and
// its Jacobian) is the one without a reference, whose whitening is taken
// at the point of evaluation; away from it the position whitening stays
// the reference's, so the position residual is L e with L fixed, while
// without a reference L moves with the point.
TEST(CtMotionFactor, HeldWhiteningIsTheReferencesAndOnlyThere) {
  std::mt19937 rng(9);
  const std::vector<double> xa = {1.0, 2.0, 5.0, 0.3, 0.2};
  const std::vector<double> xb = CtPropagate(xa, 0.5);
  CtMotionCost held(0.5, 0.3, 0.02), free(0.5, 0.3, 0.02);
  const std::vector<double> ra = Perturb(xa, rng, 0.1);
  const std::vector<double> rb = Perturb(xb, rng, 0.1);
  HoldAt(&held, ra, rb);
  Eigen::VectorXd r_held, r_free;
  std::vector<Eigen::MatrixXd> j_held, j_free;
  ASSERT_TRUE(Evaluate(held, {ra, rb}, &r_held, &j_held));
  ASSERT_TRUE(Evaluate(free, {ra, rb}, &r_free, &j_free));
  EXPECT_LT((r_held - r_free).cwiseAbs().maxCoeff(), 1e-12);
  for (int b = 0; b < 2; ++b) {
    EXPECT_LT((j_held[b] - j_free[b]).cwiseAbs().maxCoeff(),
              1e-12 * (1.0 + j_free[b].cwiseAbs().maxCoeff()));
  }
  // The position whitening at the reference, from the functor.
  Eigen::Matrix2d l_ref;
  ASSERT_TRUE(
      held.factor().PositionSqrtInformation(ra.data(), rb.data(), &l_ref));
  // Elsewhere: the held cost keeps l_ref, the free one takes its own.
  const std::vector<double> a = Perturb(xa, rng, 0.3);
  std::vector<double> b = Perturb(xb, rng, 0.3);
  b[2] += 3.0;  // a different speed: a different lateral spread
  ASSERT_TRUE(Evaluate(held, {a, b}, &r_held, nullptr));
  ASSERT_TRUE(Evaluate(free, {a, b}, &r_free, nullptr));
  double dp[2];
  held.factor().MeanDisplacement<double>(a.data(), b.data(), dp, nullptr,
                                         nullptr, nullptr);
  const Eigen::Vector2d e(b[0] - a[0] - dp[0], b[1] - a[1] - dp[1]);
  const Eigen::Matrix2d l_ref_upper = l_ref.triangularView<Eigen::Upper>();
  EXPECT_LT((r_held.head<2>() - l_ref_upper * e).cwiseAbs().maxCoeff(),
            1e-9 * (1.0 + r_held.head<2>().norm()));
  Eigen::Matrix2d l_here;
  ASSERT_TRUE(
      held.factor().PositionSqrtInformation(a.data(), b.data(), &l_here));
  const Eigen::Matrix2d l_here_upper = l_here.triangularView<Eigen::Upper>();
  EXPECT_LT((r_free.head<2>() - l_here_upper * e).cwiseAbs().maxCoeff(),
            1e-9 * (1.0 + r_free.head<2>().norm()));
  EXPECT_GT((r_held.head<2>() - r_free.head<2>()).norm(),
            1e-6 * r_free.head<2>().norm());
  // The speed, heading and turn-rate residuals do not depend on it.
  EXPECT_LT((r_held.tail<3>() - r_free.tail<3>()).cwiseAbs().maxCoeff(), 1e-12);
  // A reference where the noise cannot be evaluated is refused, and the
  // previous one stays.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> bad = {nan, nan, nan, nan, nan};
  const double* x_bad[] = {bad.data(), bad.data()};
  EXPECT_FALSE(held.SetNoiseReference(x_bad));
  Eigen::VectorXd r_again;
  ASSERT_TRUE(Evaluate(held, {a, b}, &r_again, nullptr));
  EXPECT_EQ(r_again, r_held);
}

// Moving the reference rewrites a residual evaluated under the old one
// into what evaluating again under the new one gives (the window reuses
// its cached residuals so), at the point of evaluation and away from it;
// without an earlier reference, or without residuals, it only moves it.
TEST(CtMotionFactor, MovedReferenceRewhitensResidualsAsANewEvaluation) {
  std::mt19937 rng(11);
  const std::vector<double> xa = {1.0, 2.0, 5.0, 0.3, 0.2};
  const std::vector<double> xb = CtPropagate(xa, 0.5);
  CtMotionCost cost(0.5, 0.3, 0.02);
  bool rewhitened = true;
  {
    const double* x[] = {xa.data(), xb.data()};
    Eigen::VectorXd r(5);
    r.setConstant(7.0);
    ASSERT_TRUE(cost.MoveNoiseReference(x, r.data(), &rewhitened));
    EXPECT_FALSE(rewhitened);  // there was no reference to rewrite from
    EXPECT_EQ(r, Eigen::VectorXd::Constant(5, 7.0));
  }
  for (int trial = 0; trial < 4; ++trial) {
    const std::vector<double> a = Perturb(xa, rng, 0.3);
    std::vector<double> b = Perturb(xb, rng, 0.3);
    b[2] += trial;  // other speeds: other lateral spreads
    // At the new reference itself (trial 0, 2) or away from it.
    const std::vector<double> ea = trial % 2 == 0 ? a : Perturb(a, rng, 0.2);
    const std::vector<double> eb = trial % 2 == 0 ? b : Perturb(b, rng, 0.2);
    Eigen::VectorXd r_old, r_new;
    ASSERT_TRUE(Evaluate(cost, {ea, eb}, &r_old, nullptr));
    const double* x[] = {a.data(), b.data()};
    Eigen::VectorXd moved = r_old;
    ASSERT_TRUE(cost.MoveNoiseReference(x, moved.data(), &rewhitened));
    ASSERT_TRUE(rewhitened);
    ASSERT_TRUE(Evaluate(cost, {ea, eb}, &r_new, nullptr));
    EXPECT_GT((r_new - r_old).norm(), 1e-6 * r_new.norm());
    EXPECT_LT((moved - r_new).cwiseAbs().maxCoeff(),
              1e-12 * (1.0 + r_new.norm()));
  }
  // A reference that cannot be held is refused: neither it nor the
  // residuals change.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> bad(5, nan);
  const double* x_bad[] = {bad.data(), bad.data()};
  Eigen::VectorXd r = Eigen::VectorXd::Ones(5);
  EXPECT_FALSE(cost.MoveNoiseReference(x_bad, r.data(), &rewhitened));
  EXPECT_FALSE(rewhitened);
  EXPECT_EQ(r, Eigen::VectorXd::Ones(5));
}

// Both speeds exactly zero, and the end state equal to the start: the
// lateral variance is then the product term alone. Finite residual and
// Jacobian, no NaN.
TEST(CtMotionFactor, AtRestIsFiniteAndWellPosed) {
  std::unique_ptr<ceres::CostFunction> cost(new CtMotionCost(0.1, 0.3, 0.02));
  const std::vector<double> x = {1.0, 2.0, 0.0, 0.7, 0.0};
  Eigen::VectorXd r;
  std::vector<Eigen::MatrixXd> jac;
  ASSERT_TRUE(Evaluate(*cost, {x, x}, &r, &jac));
  EXPECT_TRUE(r.allFinite());
  EXPECT_LT(r.cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_TRUE(jac[0].allFinite());
  EXPECT_TRUE(jac[1].allFinite());
  // Well posed: the Jacobian with respect to x_b has full rank 5 (every
  // component of x_b is pinned given x_a).
  Eigen::FullPivLU<Eigen::MatrixXd> lu(jac[1]);
  EXPECT_EQ(lu.rank(), 5);
  // A sideways step at rest costs a finite, positive amount.
  const std::vector<double> side = {1.0 - std::sin(0.7) * 1e-4,
                                    2.0 + std::cos(0.7) * 1e-4, 0.0, 0.7, 0.0};
  ASSERT_TRUE(Evaluate(*cost, {x, side}, &r, nullptr));
  EXPECT_TRUE(std::isfinite(r.squaredNorm()));
  EXPECT_GT(std::abs(r[1]), 0.0);
}

// With no noise (constant v and omega) the mean path is the true path: the
// residual vanishes, including across the heading wrap.
TEST(CtMotionFactor, NoiseFreeTurnHasZeroResidual) {
  const std::vector<CtCase> cases = {
      {"straight", {0.0, 0.0, 5.0, 0.3, 0.0}, 0.5},
      {"turn", {0.0, 0.0, 5.0, 0.3, 0.2}, 0.5},
      {"across the wrap", {0.0, 0.0, 5.0, kPi - 0.05, 0.4}, 0.5},
      {"backwards across the wrap", {0.0, 0.0, 5.0, -kPi + 0.05, -0.4}, 0.5},
      {"fast turn", {0.0, 0.0, 8.0, 1.0, 2.0}, 0.5},
  };
  for (const CtCase& c : cases) {
    std::unique_ptr<ceres::CostFunction> cost(
        new CtMotionCost(c.dt, 0.3, 0.02));
    Eigen::VectorXd r;
    ASSERT_TRUE(Evaluate(*cost, {c.xa, CtPropagate(c.xa, c.dt)}, &r, nullptr));
    EXPECT_LT(r.cwiseAbs().maxCoeff(), 1e-6) << c.name << ": " << r.transpose();
  }
}

// A full turn of heading between the states is the same heading: the
// factor wraps phi_b - phi_a - omega_a dt.
TEST(CtMotionFactor, HeadingResidualIsWrapped) {
  std::unique_ptr<ceres::CostFunction> cost(new CtMotionCost(0.5, 0.3, 0.02));
  const std::vector<double> xa = {0.0, 0.0, 5.0, kPi - 0.01, 0.0};
  std::vector<double> xb = CtPropagate(xa, 0.5);
  Eigen::VectorXd r1, r2;
  ASSERT_TRUE(Evaluate(*cost, {xa, xb}, &r1, nullptr));
  xb[3] += kTwoPi;
  ASSERT_TRUE(Evaluate(*cost, {xa, xb}, &r2, nullptr));
  EXPECT_LT((r1 - r2).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT(r1.cwiseAbs().maxCoeff(), 1e-6);
}

// Draws x_b from x_a by simulating the continuous process
//   dv = w_v, domega = w_omega, dphi = omega, dp = v [cos phi, sin phi]
// with steps of h: the simplified weak Euler scheme (Kloeden & Platen 14.1),
// whose Wiener increments are two-point, +-sqrt(q h) with probability 1/2
// each: the same first and second moments as Gaussian increments, so the
// same weak (distributional) limit, at a fraction of the cost. phi and p are
// integrated by the trapezoidal rule; cos and sin of phi are advanced by the
// rotation through the step's heading change.
std::vector<double> SimulateCt(const std::vector<double>& xa, double dt,
                               double q_speed, double q_turn_rate, double h,
                               std::mt19937_64& rng) {
  const int steps = static_cast<int>(std::lround(dt / h));
  h = dt / steps;
  const double sv = std::sqrt(q_speed * h), sw = std::sqrt(q_turn_rate * h);
  double p1 = xa[0], p2 = xa[1], v = xa[2], phi = xa[3], w = xa[4];
  double c = std::cos(phi), s = std::sin(phi);
  uint64_t bits = 0;
  int left = 0;
  for (int k = 0; k < steps; ++k) {
    if (left == 0) {
      bits = rng();
      left = 32;
    }
    const double v_next = v + ((bits & 1) ? sv : -sv);
    const double w_next = w + ((bits & 2) ? sw : -sw);
    bits >>= 2;
    --left;
    const double dphi = 0.5 * h * (w + w_next);
    const double cd = 1.0 - 0.5 * dphi * dphi * (1.0 - dphi * dphi / 12.0);
    const double sd = dphi * (1.0 - dphi * dphi / 6.0);
    const double c_next = c * cd - s * sd, s_next = s * cd + c * sd;
    p1 += 0.5 * h * (v * c + v_next * c_next);
    p2 += 0.5 * h * (v * s + v_next * s_next);
    v = v_next;
    w = w_next;
    phi += dphi;
    c = c_next;
    s = s_next;
  }
  return {p1, p2, v, WrapAngle(phi), w};
}

struct StatCase {
  std::string name;
  std::vector<double> xa;
  double q_speed;
  double q_turn_rate;
  // The position covariance's model-error floor is active (neither axis's
  // variance below CtMotionFactor::kMinAxisRatio of the other's): at rest
  // without turning the exact lateral variance is far below that, and the
  // factor is deliberately looser there than the process.
  bool floored = false;
};

void PrintTo(const StatCase& c, std::ostream* os) { *os << c.name; }

class CtMotionStatistics : public ::testing::TestWithParam<StatCase> {};

// The whitened residual of draws from the true process has mean 0 and
// covariance I. With N samples a mean has standard error 1/sqrt(N), a
// variance sqrt(2/N) and a correlation 1/sqrt(N); each entry must lie within
// 5 standard errors. Where the floor is active the position part is
// conservative instead: its covariance's larger eigenvalue is 1, the
// smaller one at most 1 (the floor only adds variance, along one axis).
TEST_P(CtMotionStatistics, WhitenedResidualIsStandardNormal) {
  const StatCase& c = GetParam();
  const double dt = 0.5;
  const int kSamples = 6000;
  // No reference: each draw is whitened by the covariance at its own end
  // points.
  std::unique_ptr<ceres::CostFunction> cost(
      new CtMotionCost(dt, c.q_speed, c.q_turn_rate));
  std::mt19937_64 rng(20240);
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(5);
  Eigen::MatrixXd second = Eigen::MatrixXd::Zero(5, 5);
  for (int k = 0; k < kSamples; ++k) {
    const std::vector<double> xb =
        SimulateCt(c.xa, dt, c.q_speed, c.q_turn_rate, 1e-4, rng);
    Eigen::VectorXd r;
    ASSERT_TRUE(Evaluate(*cost, {c.xa, xb}, &r, nullptr));
    ASSERT_TRUE(r.allFinite());
    mean += r;
    second += r * r.transpose();
  }
  mean /= kSamples;
  second /= kSamples;
  const Eigen::MatrixXd cov = second - mean * mean.transpose();
  const double se_mean = 1.0 / std::sqrt(kSamples);
  const double se_var = std::sqrt(2.0 / kSamples);
  const double se_cov = 1.0 / std::sqrt(kSamples);
  const char* names[5] = {"along", "lateral", "speed", "heading", "turn rate"};
  std::ostringstream summary;
  summary << c.name << ": mean " << mean.transpose() << "\ncovariance\n" << cov;
  SCOPED_TRACE(summary.str());
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(mean[i], 0.0, 5 * se_mean) << "mean of " << names[i];
    if (c.floored && i < 2) continue;  // the position part: below
    EXPECT_NEAR(cov(i, i), 1.0, 5 * se_var) << "variance of " << names[i];
    for (int j = 0; j < i; ++j) {
      EXPECT_NEAR(cov(i, j), 0.0, 5 * se_cov)
          << "covariance of " << names[i] << " and " << names[j];
    }
  }
  if (c.floored) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(
        Eigen::Matrix2d(cov.topLeftCorner(2, 2)));
    EXPECT_NEAR(eig.eigenvalues()[1], 1.0, 5 * se_var) << "the unfloored axis";
    EXPECT_GT(eig.eigenvalues()[0], 0.0);
    EXPECT_LE(eig.eigenvalues()[0], 1.0 + 5 * se_var) << "the floored axis";
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, CtMotionStatistics,
    ::testing::Values(
        StatCase{"Moving", {0.0, 0.0, 5.0, 0.4, 0.1}, 0.5, 0.05},
        StatCase{"MovingNearWrap", {0.0, 0.0, 5.0, kPi - 0.05, 0.2}, 0.5, 0.05},
        StatCase{"AtRest", {0.0, 0.0, 0.0, 0.4, 0.0}, 0.5, 0.05, true},
        StatCase{"SpinningAtRest", {0.0, 0.0, 0.0, 0.4, 0.5}, 0.5, 0.05},
        StatCase{"FastTurn", {0.0, 0.0, 5.0, 0.4, 2.0}, 0.5, 0.05},
        StatCase{"TurnScenario", {0.0, 0.0, 8.0, 0.5, 0.05}, 0.05, 0.002}),
    [](const ::testing::TestParamInfo<StatCase>& info) {
      return info.param.name;
    });

}  // namespace
}  // namespace fgs
