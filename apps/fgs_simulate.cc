// fgs_simulate: a true trajectory and measurements for a setup.

#include <cmath>
#include <iostream>

#include "apps/app_util.h"
#include "gflags/gflags.h"
#include "problems/log.h"
#include "problems/output_file.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "problems/trajectory.h"

DEFINE_string(setup, "",
              "sensor setup (YAML); each sensor's `rate` (Hz, default 1) sets "
              "its row rate");
DEFINE_double(duration, 0.0,
              "seconds to simulate after the prior's time (> 0)");
DEFINE_uint64(seed, 1, "random seed");
DEFINE_double(reversion_time, 0.0,
              "seconds; > 0: the speed and turn rate (cv: the velocity) "
              "revert to the prior's mean with this time constant, so that "
              "a long drive stays bounded (the estimators still assume the "
              "random walk); 0: the motion model's random walk itself");
DEFINE_string(log, "", "output: the measurement log (CSV)");
DEFINE_string(truth, "", "output: the true state at every state time (CSV)");
DEFINE_string(truth_biases, "",
              "optional output: the true biases and scales, in fgs_smooth's "
              "--biases_out format without covariance columns (a random-walk "
              "bias at every row time of its sensor, its true path)");

int main(int argc, char** argv) {
  fgs::InitProgram(
      "Simulates a setup: draws the initial state from the prior, the "
      "trajectory from the motion model's process noise, and every sensor's "
      "rows with its noise, bias and scale. A bias's or scale's true value "
      "is its `true_value` if the setup gives one (the estimators ignore "
      "it), else a held `value`, else a draw from its prior, else 0.\n"
      "usage: fgs_simulate --setup=setup.yaml --duration=60 --seed=1 "
      "--log=log.csv --truth=truth.csv [--truth_biases=biases.csv] "
      "[--reversion_time=120]",
      &argc, &argv);
  using fgs::Fail;
  fgs::Status s = fgs::NoPositionalArguments(argc, argv);
  if (s.ok())
    s = fgs::RequireFlags(
        {{"setup", FLAGS_setup}, {"log", FLAGS_log}, {"truth", FLAGS_truth}});
  if (s.ok())
    s = fgs::CheckOutputs({{"setup", FLAGS_setup}},
                          {{"log", FLAGS_log},
                           {"truth", FLAGS_truth},
                           {"truth_biases", FLAGS_truth_biases}});
  if (!s.ok()) return Fail(s);
  // The truth is integrated in steps of 5 ms: 1e6 s is 2e8 steps, about a
  // minute; 1e7 s would take ten.
  if (!(FLAGS_duration > 0.0) || FLAGS_duration > 1e6) {
    return Fail(fgs::Status::Error("--duration must be in (0, 1e6] seconds"));
  }
  if (!(FLAGS_reversion_time >= 0.0) || !std::isfinite(FLAGS_reversion_time)) {
    return Fail(fgs::Status::Error(
        "--reversion_time must be 0 (none) or a positive number of seconds"));
  }
  fgs::Setup setup;
  if (s = fgs::LoadSetup(FLAGS_setup, &setup); !s.ok()) return Fail(s);
  // Bound the memory: at most 5e7 rows in all (a few GB), not per sensor.
  double total_rows = 0.0;
  for (const fgs::SensorSpec& sensor : setup.sensors)
    total_rows += FLAGS_duration * sensor.rate;
  if (total_rows > 5e7) {
    return Fail(fgs::Status::AtLine(
        FLAGS_setup, 0,
        "--duration times the sensors' rates gives " +
            fgs::FormatDouble(std::round(total_rows)) +
            " rows, more than 5e7: lower the rates or the duration"));
  }
  fgs::Simulation sim;
  fgs::SimulationOptions options;
  options.reversion_time = FLAGS_reversion_time;
  if (s = fgs::Simulate(setup, FLAGS_duration, FLAGS_seed, options, &sim);
      !s.ok())
    return Fail(s);
  if (sim.rows.empty()) {
    return Fail(fgs::Status::Error(
        "no rows: the duration is shorter than every sensor's period"));
  }
  if (s = fgs::WriteLog(FLAGS_log, setup, sim.rows); !s.ok()) return Fail(s);
  std::string truth = "t";
  for (int i = 1; i <= setup.state_dim(); ++i)
    truth += ",x" + std::to_string(i);
  truth += "\n";
  for (size_t k = 0; k < sim.t.size(); ++k) {
    truth += fgs::FormatDouble(sim.t[k]);
    for (int i = 0; i < sim.x[k].size(); ++i)
      truth += "," + fgs::FormatDouble(sim.x[k][i]);
    truth += "\n";
  }
  if (s = fgs::WriteFileAtomically(FLAGS_truth, truth); !s.ok()) return Fail(s);
  if (!FLAGS_truth_biases.empty()) {
    if (s = fgs::WriteParameterEstimates(FLAGS_truth_biases,
                                         sim.true_parameters);
        !s.ok())
      return Fail(s);
  }
  std::cout << "simulated " << sim.rows.size() << " rows and " << sim.t.size()
            << " states over " << FLAGS_duration << " s\n";
  for (const auto& [name, b] : sim.biases) {
    std::cout << "  true bias " << name << ":";
    for (int i = 0; i < b.size(); ++i) std::cout << " " << b[i];
    std::cout << "\n";
  }
  for (const auto& [name, k] : sim.scales)
    std::cout << "  true scale " << name << ": " << k << "\n";
  return 0;
}
