// The simulator: a true trajectory drawn from the motion model's own process
// noise, and every sensor's rows with its noise, bias and scale.
//
// - The initial state is drawn from the prior.
// - The truth is integrated on a fine grid (steps of at most 5 ms) that
//   contains every row time: cv exactly by F and Q; ct with exact Wiener
//   increments of v and of (phi, omega), and the position by the exact arc
//   of each step.
// - Sensor k reports at t0 + i / rate_k (setup key `rate`, Hz, default 1).
// - The true value of a bias or scale (the first state of a random walk):
//   its `true_value` if the setup gives one; else a held `value` (no prior);
//   else a draw from the prior the estimators use, N(value or 0, cov); else
//   zero. A random-walk bias walks from it with its Q. Integrated types measure
//   the true integral over the interval since the sensor's previous row (the
//   prior's time for the first).
// - With a reversion time tau (SimulationOptions), the components the
//   process noise drives (cv's velocity, ct's speed and turn rate) revert
//   to the prior's mean: after each step of h, x_i <- m_i + (x_i - m_i)
//   exp(-h / tau), an Ornstein-Uhlenbeck process of stationary variance
//   q tau / 2. The estimators still assume the random walk; over a step the
//   difference, h / tau of the deviation, is far below the step's noise,
//   and a long drive stays a drive (a random walk's turn rate wanders
//   without bound: sqrt(q_turn_rate T)).

#ifndef FGS_PROBLEMS_SIMULATOR_H_
#define FGS_PROBLEMS_SIMULATOR_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/status.h"
#include "problems/trajectory.h"

namespace fgs {

struct Simulation {
  std::vector<Measurement> rows;  // sorted by time
  // The truth at the prior's time and at every distinct row time.
  std::vector<double> t;
  std::vector<Eigen::VectorXd> x;
  // The true bias (at the end of the run, for random walks) and scale.
  std::map<std::string, Eigen::VectorXd> biases;
  std::map<std::string, double> scales;
  // The same as rows for WriteParameterEstimates (no covariance): a
  // constant bias or a scale ("name:scale") once, at the prior's time; a
  // random-walk bias at every row time of its sensor, its true path.
  std::vector<ParameterEstimate> true_parameters;
};

struct SimulationOptions {
  double reversion_time = 0.0;  // seconds; 0: the random walk itself
};

Status Simulate(const Setup& setup, double duration, uint64_t seed,
                Simulation* sim);
Status Simulate(const Setup& setup, double duration, uint64_t seed,
                const SimulationOptions& options, Simulation* sim);

}  // namespace fgs

#endif  // FGS_PROBLEMS_SIMULATOR_H_
