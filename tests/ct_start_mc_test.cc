// Monte Carlo of SmoothLog's own start on plain ct logs (simulated by
// fgs::Simulate from the setup itself, so the model is exact): a vehicle at
// ~10 m/s for 200 s whose turn rate varies slowly (q_turn_rate 1e-4), a gyro
// and a wheel speed at 10 Hz, gnss (2 m) at 1 Hz; no biases or scales. Every
// seed must converge from fgs's own start (the default options) and reach
// the cost of the start from the truth (to 1e-6 relative) in at least 98 %
// of the seeds; the misses are printed with both costs.
//
// Found with the calibration Monte Carlo (calibration_mc_test.cc): on such
// logs the start's forward filter lets the heading depart from the truth by
// up to ~1-2.7 rad while its positions follow the gnss, the start's cost is
// ~1e11 to 1e13, and the solver stops at 200 iterations far from the
// optimum, which the truth start reaches in ~6 iterations.

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "problems/trajectory.h"
#include "solver/batch_smoother.h"

namespace fgs {
namespace {

std::string CtSetup(double q_speed) {
  return R"(
state: ct
motion: {q_speed: )" +
         std::to_string(q_speed) + R"(, q_turn_rate: 0.0001}
prior:
  t: 0.0
  mean: [0, 0, 10, 0, 0]
  std: [2, 2, 0.5, 0.1, 0.02]
sensors:
  gyro:
    type: yaw_rate
    std: [0.005]
    rate: 10
  wheel:
    type: speed
    std: [0.05]
    rate: 10
  gnss:
    type: gnss_position
    std: [2.0, 2.0]
    rate: 1
)";
}

void ExpectConvergesToTheOptimum(double q_speed, uint64_t first_seed,
                                 int seeds) {
  fgs::Setup setup;
  const Status parsed = ParseSetup(CtSetup(q_speed), "ct.yaml", &setup);
  ASSERT_TRUE(parsed.ok()) << parsed.message();
  int converged = 0, at_optimum = 0;
  for (int i = 0; i < seeds; ++i) {
    const uint64_t seed = first_seed + i;
    Simulation sim;
    Status s = Simulate(setup, 200.0, seed, &sim);
    ASSERT_TRUE(s.ok()) << s.message();
    StateTable truth;
    truth.path = "truth_" + std::to_string(seed);
    truth.dim = setup.state_dim();
    for (int c = 0; c < truth.dim; ++c) truth.columns.push_back(c);
    truth.t = sim.t;
    truth.x = sim.x;
    for (size_t k = 0; k < sim.t.size(); ++k) {
      truth.lines.push_back(static_cast<int>(k) + 2);
    }
    const std::string log = "ct_" + std::to_string(seed) + ".csv";

    SmootherOptions from_truth;
    from_truth.initial_states = &truth;
    from_truth.allow_unconverged = true;
    from_truth.compute_covariances = false;
    SmootherResult best;
    s = SmoothLog(setup, sim.rows, log, from_truth, &best);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_TRUE(best.converged) << log << ": from the truth: " << best.message;

    SmootherResult own;
    s = SmoothLog(setup, sim.rows, log, SmootherOptions(), &own);
    EXPECT_TRUE(s.ok()) << log << " from its own start: " << s.message()
                        << " (from the truth: cost " << best.final_cost
                        << " in " << best.iterations << " iterations)";
    if (!s.ok()) continue;
    ++converged;
    if (own.final_cost <= best.final_cost * (1 + 1e-6) + 1e-9) {
      ++at_optimum;
    } else {
      std::printf("  %s: own-start cost %.10g, truth-start cost %.10g\n",
                  log.c_str(), own.final_cost, best.final_cost);
    }
  }
  std::printf(
      "  q_speed %g: %d of %d converged from their own start, %d at "
      "the optimum\n",
      q_speed, converged, seeds, at_optimum);
  EXPECT_EQ(converged, seeds);
  EXPECT_GE(at_optimum, static_cast<int>(std::ceil(0.98 * seeds)));
}

// Speed nearly constant too (q_speed 1e-4).
TEST(CtStartMonteCarlo, SteadyVehicleConvergesFromItsOwnStart) {
  ExpectConvergesToTheOptimum(1e-4, 400, 30);
}

// A speed that wanders by a few m/s over the run (q_speed 0.05).
TEST(CtStartMonteCarlo, SlowlyTurningCarConvergesFromItsOwnStart) {
  ExpectConvergesToTheOptimum(0.05, 400, 30);
}

}  // namespace
}  // namespace fgs
