// The simulator's true values (docs/formats.md, "Bias and scale semantics"):
// `true_value` is the truth and the estimators ignore it; a held `value` is
// the truth; a prior centred at `value` is drawn from; a random walk's path
// is recorded at every row time of its sensor and starts at its true value.

#include "problems/simulator.h"

#include <cmath>
#include <string>

#include "gtest/gtest.h"
#include "problems/setup.h"

namespace fgs {
namespace {

constexpr const char* kSetup = R"(state: ct
motion: {q_speed: 0.1, q_turn_rate: 0.01}
prior:
  t: 2
  mean: [0, 0, 5, 0, 0]
  std: [1, 1, 1, 0.1, 0.01]
sensors:
  gyro:
    type: yaw_rate
    std: [0.005]
    rate: 4
    bias: {model: random_walk, q: 1e-4, prior_std: [0.05], true_value: [0.02]}
  wheel:
    type: speed
    std: [0.05]
    rate: 2
    scale: {model: constant, prior_std: [0.05], true_value: [0.03]}
  gnss:
    type: gnss_position
    std: [1, 1]
    bias: {model: constant, value: [10, -20], prior_std: [0.5, 0.5]}
  radar:
    type: range_bearing
    std: [0.5, 0.01]
    bias: {model: constant, value: [0.25, 0.001]}
)";

Setup Parse(const std::string& text) {
  fgs::Setup setup;
  const Status s = ParseSetup(text, "sim.yaml", &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return setup;
}

TEST(SimulatorTruth, TrueValueIsTheTruthAndTheEstimatorsIgnoreIt) {
  const fgs::Setup setup = Parse(kSetup);
  const SensorSpec& wheel = setup.sensors[setup.FindSensor("wheel")];
  // For the estimators the wheel scale is estimated from its prior at 0.
  EXPECT_TRUE(wheel.scale.estimated());
  EXPECT_FALSE(wheel.scale.has_value);
  EXPECT_EQ(wheel.scale.value[0], 0.0);
  Simulation sim;
  ASSERT_TRUE(Simulate(setup, 10.0, 3, &sim).ok());
  EXPECT_EQ(sim.scales.at("wheel"), 0.03);
  // The held radar bias is its value; nothing is drawn for it.
  EXPECT_EQ(sim.biases.at("radar")[0], 0.25);
  EXPECT_EQ(sim.biases.at("radar")[1], 0.001);
  // And true_value survives SetupToYaml (fgs_calibrate's output).
  fgs::Setup again;
  ASSERT_TRUE(ParseSetup(SetupToYaml(setup), "again.yaml", &again).ok());
  const SensorSpec& w2 = again.sensors[again.FindSensor("wheel")];
  ASSERT_TRUE(w2.scale.has_true_value);
  EXPECT_EQ(w2.scale.true_value[0], 0.03);
}

TEST(SimulatorTruth, APriorCentredAtValueIsDrawnFrom) {
  // gnss: value [10, -20], prior_std 0.5: over 400 seeds the true bias has
  // that mean and std (4 standard errors: 0.1 on the mean).
  const fgs::Setup setup = Parse(kSetup);
  double sum = 0, sum2 = 0;
  const int n = 400;
  for (int seed = 1; seed <= n; ++seed) {
    Simulation sim;
    ASSERT_TRUE(Simulate(setup, 1.0, seed, &sim).ok());
    const double b = sim.biases.at("gnss")[1];
    sum += b;
    sum2 += b * b;
  }
  const double mean = sum / n, std = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, -20.0, 0.1);
  EXPECT_NEAR(std, 0.5, 0.08);
}

TEST(SimulatorTruth, RandomWalkPathIsRecordedAtEveryRowOfItsSensor) {
  const fgs::Setup setup = Parse(kSetup);
  Simulation sim;
  ASSERT_TRUE(Simulate(setup, 10.0, 5, &sim).ok());
  const int gyro = setup.FindSensor("gyro");
  std::vector<double> row_times;
  for (const Measurement& m : sim.rows) {
    if (m.sensor == gyro) row_times.push_back(m.t);
  }
  std::vector<const ParameterEstimate*> path;
  int constants = 0;
  for (const ParameterEstimate& p : sim.true_parameters) {
    EXPECT_EQ(p.cov.size(), 0);
    if (p.sensor == "gyro") {
      path.push_back(&p);
    } else {
      ++constants;
      EXPECT_EQ(p.t, 2.0) << p.sensor;  // the prior's time
    }
  }
  EXPECT_EQ(constants, 3);  // wheel:scale, gnss, radar
  ASSERT_EQ(path.size(), row_times.size());
  ASSERT_EQ(path.size(), 40u);
  EXPECT_EQ(path.front()->value[0], 0.02);  // the walk starts at true_value
  bool moved = false;
  for (size_t i = 0; i < path.size(); ++i) {
    EXPECT_EQ(path[i]->t, row_times[i]);
    moved |= path[i]->value[0] != 0.02;
  }
  EXPECT_TRUE(moved);
  // The final value is the one Simulate reports as the bias.
  EXPECT_EQ(path.back()->value[0], sim.biases.at("gyro")[0]);
}

TEST(SimulatorTruth, ImpossibleTrueScaleIsAnErrorWithItsLine) {
  std::string text = kSetup;
  text.replace(text.find("true_value: [0.03]"), 18, "true_value: [-1.5]");
  fgs::Setup setup;
  const Status s = ParseSetup(text, "sim.yaml", &setup);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("sim.yaml:17"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("true_value of -1.5"), std::string::npos)
      << s.message();
}

// The speed and turn rate over a long ct drive (q_speed 0.1, q_turn_rate
// 0.01): their mean and variance over the truth's rows.
struct Moments {
  double mean_v = 0.0, var_v = 0.0, mean_w = 0.0, var_w = 0.0;
};
Moments DrivenMoments(const Simulation& sim) {
  Moments m;
  const double n = static_cast<double>(sim.x.size());
  for (const Eigen::VectorXd& x : sim.x) {
    m.mean_v += x[2] / n;
    m.mean_w += x[4] / n;
  }
  for (const Eigen::VectorXd& x : sim.x) {
    m.var_v += (x[2] - m.mean_v) * (x[2] - m.mean_v) / n;
    m.var_w += (x[4] - m.mean_w) * (x[4] - m.mean_w) / n;
  }
  return m;
}

// With a reversion time tau the driven components are an Ornstein-Uhlenbeck
// process about the prior's mean (5 m/s, 0 rad/s): stationary variance
// q tau / 2. Over 400 tau the time averages are within a few percent of it
// (the tolerances are about 5 standard errors); a reversion that pulled the
// wrong component, toward the wrong mean or at the wrong rate fails.
TEST(SimulatorReversion, DrivenComponentsAreStationaryAboutThePriorMean) {
  const fgs::Setup setup = Parse(kSetup);
  SimulationOptions options;
  options.reversion_time = 10.0;
  Simulation sim;
  ASSERT_TRUE(Simulate(setup, 4000.0, 3, options, &sim).ok());
  const Moments m = DrivenMoments(sim);
  EXPECT_NEAR(m.mean_v, 5.0, 0.25);
  EXPECT_NEAR(m.mean_w, 0.0, 0.08);
  EXPECT_NEAR(m.var_v, 0.1 * 10.0 / 2.0, 0.15);
  EXPECT_NEAR(m.var_w, 0.01 * 10.0 / 2.0, 0.015);
}

// Without it the truth is the motion model's own random walk: over the
// same 4000 s the turn rate's spread is that of a walk, sqrt(q T) =
// 6.3 rad/s at the end, far beyond the reverting process's 0.22.
TEST(SimulatorReversion, NoneByDefaultLeavesTheRandomWalk) {
  const fgs::Setup setup = Parse(kSetup);
  Simulation walk, reverting;
  ASSERT_TRUE(Simulate(setup, 4000.0, 3, &walk).ok());
  SimulationOptions options;
  options.reversion_time = 10.0;
  ASSERT_TRUE(Simulate(setup, 4000.0, 3, options, &reverting).ok());
  EXPECT_GT(DrivenMoments(walk).var_w, 20.0 * DrivenMoments(reverting).var_w);
  // The same draws: the first step's state differs only by the pull.
  ASSERT_GT(walk.x.size(), 1u);
  EXPECT_NEAR(walk.x[1][0], reverting.x[1][0], 1e-2);
}

TEST(SimulatorReversion, NegativeOrNotFiniteIsAnError) {
  const fgs::Setup setup = Parse(kSetup);
  Simulation sim;
  for (double tau : {-1.0, std::nan("")}) {
    SimulationOptions options;
    options.reversion_time = tau;
    const Status s = Simulate(setup, 10.0, 1, options, &sim);
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find("reversion time"), std::string::npos)
        << s.message();
  }
}

}  // namespace
}  // namespace fgs
