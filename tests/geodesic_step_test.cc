// The solver core's geodesic step (solver/core/trust_region.h): the path
// x(t) = x + t v + t^2 a / 2, with the acceleration
//   (J^T J + lambda D^2) a = -J^T r_vv
// of the step v, and the cost's quadratic along that path.
//
// The log: data/turn's ct setup (yaw rate with a random-walk bias, wheel
// speed, gnss) simulated by fgs::Simulate. Its speed is a random walk that
// crosses zero, where the heading is hardly determined and the position
// residual v [cos phi, sin phi] bends sharply.

#include <cmath>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "gtest/gtest.h"
#include "problems/factor_graph.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/batch_smoother.h"
#include "solver/core/block_qr.h"
#include "solver/core/linearizer.h"
#include "solver/initializer.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

Setup TurnSetup() {
  Setup setup;
  const Status s =
      LoadSetup(testing::SourceDir() + "/data/turn/setup.yaml", &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return setup;
}

// The number of times the true speed (x3) changes sign.
int SpeedZeroCrossings(const Simulation& sim) {
  int crossings = 0;
  for (size_t k = 1; k < sim.x.size(); ++k) {
    if ((sim.x[k][2] > 0.0) != (sim.x[k - 1][2] > 0.0)) ++crossings;
  }
  return crossings;
}

// The path's slope and curvature (CurvatureAlong's, with SlopeAlong of a)
// are the cost's first and second derivatives along x(t): by central
// differences of the true cost at t = +-1 on a short step (v a thousandth
// of the Gauss-Newton step from the automatic start, so that the
// differences' error, of fourth order, is negligible).
TEST(GeodesicStep, PathCurvatureIsTheCostsSecondDerivativeAlongIt) {
  const fgs::Setup setup = TurnSetup();
  Simulation sim;
  ASSERT_TRUE(Simulate(setup, 2000.0, 4, &sim).ok());
  ASSERT_GT(SpeedZeroCrossings(sim), 5);
  FactorGraph graph;
  ASSERT_TRUE(BuildFactorGraph(setup, sim.rows, "sim.csv", &graph).ok());
  InitializeStates(InitialGuess::kSmoother, &graph);
  LeastSquares& problem = *graph.problem;
  ASSERT_TRUE(problem.HoldNoiseAtCurrentPoint());
  const Ordering ordering(problem, graph.OrderedBlocks(true));
  BlockQr qr(ordering.sizes(), ordering.partition());
  double f0 = 0.0;
  ASSERT_FALSE(Linearize(problem, ordering, &qr, &f0).failed());
  ASSERT_TRUE(qr.Factorize());
  const Eigen::VectorXd v = 1e-3 * qr.Step();

  double slope = 0.0, gn = 0.0, second = 0.0;
  std::vector<Eigen::VectorXd> r_vv;
  ASSERT_TRUE(
      CurvatureAlong(problem, ordering, qr, v, &slope, &gn, &second, &r_vv));
  const Eigen::VectorXd a = -qr.SolveNormalOfRows(r_vv);
  // SlopeAlong is r^T J d from the rows held: CurvatureAlong's slope, bit
  // for bit, along v.
  EXPECT_EQ(SlopeAlong(ordering, qr, v), slope);
  const double path_second = second + SlopeAlong(ordering, qr, a);

  const std::vector<double> saved = SaveValues(problem, ordering);
  auto cost_at = [&](double t) {
    ApplyStep(t * v + (0.5 * t * t) * a, problem, ordering);
    double f = 0.0;
    EXPECT_FALSE(EvaluateCost(problem, ordering, &f).failed());
    RestoreValues(saved, problem, ordering);
    return f;
  };
  const double plus = cost_at(1.0), minus = cost_at(-1.0);
  const double path_curvature = gn + path_second;
  const double line_curvature = gn + second;
  ASSERT_GT(path_curvature, 0.0);
  EXPECT_NEAR(0.5 * (plus - minus), slope, 1e-4 * std::abs(slope));
  EXPECT_NEAR(plus + minus - 2.0 * f0, path_curvature, 1e-3 * path_curvature);
  // The tolerance is finer than the acceleration's share, so that a wrong
  // a (sign, factor, or none) fails.
  EXPECT_GT(std::abs(line_curvature - path_curvature), 3e-3 * path_curvature)
      << "the path and the line hardly differ here: the test shows nothing";
}

// The logs that the straight step took 29 and 34 iterations on (one scale
// for the whole step, cut by a few states near zero speed) converge in few.
TEST(GeodesicStep, CtLogsCrossingZeroSpeedConvergeInFewIterations) {
  const fgs::Setup setup = TurnSetup();
  for (uint64_t seed : {4, 5}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    Simulation sim;
    ASSERT_TRUE(Simulate(setup, 2000.0, seed, &sim).ok());
    EXPECT_GT(SpeedZeroCrossings(sim), 5);
    SmootherOptions options;
    options.compute_covariances = false;
    SmootherResult result;
    const Status s = SmoothLog(setup, sim.rows, "sim.csv", options, &result);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_TRUE(result.converged) << result.message;
    EXPECT_LE(result.iterations, 15);
  }
}

}  // namespace
}  // namespace fgs
