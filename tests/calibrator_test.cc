// The calibrator (solver/calibrator.h, fgs_calibrate) on simulated logs with
// known offsets and scales: accuracy and honest covariances over many seeds,
// the shrinking std as logs are added, one calibration shared by logs of
// different trajectories (checked against the information identity of a
// linear problem), observability failures by name, the round trip through
// the calibrated setup into SmoothLog and fgs_smooth, noise re-estimation,
// and bad input.

#include "solver/calibrator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "Eigen/Dense"
#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "problems/trajectory.h"
#include "solver/batch_smoother.h"
#include "solver/core/progress.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::FileExists;
using testing::MakeTempDir;
using testing::RunProgram;
using testing::WriteText;

Setup Parse(const std::string& yaml) {
  fgs::Setup setup;
  const Status s = ParseSetup(yaml, "test.yaml", &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return setup;
}

// The setup with the true values of the calibration parameters held fixed
// (what the simulator draws from).
Setup WithTrueValues(Setup setup,
                     const std::map<std::string, std::vector<double>>& values) {
  for (const auto& [key, v] : values) {
    const size_t colon = key.find(':');
    const std::string name = key.substr(0, colon);
    const bool is_scale = colon != std::string::npos;
    const int s = setup.FindSensor(name);
    EXPECT_GE(s, 0) << name;
    ParameterSpec& p =
        is_scale ? setup.sensors[s].scale : setup.sensors[s].bias;
    p.model = ParameterModel::kConstant;
    p.dim = static_cast<int>(v.size());
    p.has_value = true;
    p.value = Eigen::Map<const Eigen::VectorXd>(v.data(), v.size());
    p.has_prior = false;
  }
  return setup;
}

// A log (and optionally its truth, given columns) simulated from truth_setup.
CalibrationLog SimulatedLog(const Setup& truth_setup, double duration,
                            uint64_t seed,
                            const std::vector<int>& truth_columns = {}) {
  Simulation sim;
  const Status s = Simulate(truth_setup, duration, seed, &sim);
  EXPECT_TRUE(s.ok()) << s.message();
  CalibrationLog log;
  log.path = "sim" + std::to_string(seed) + ".csv";
  log.rows = sim.rows;
  if (!truth_columns.empty()) {
    log.has_truth = true;
    log.truth.path = "truth" + std::to_string(seed) + ".csv";
    log.truth.dim = truth_setup.state_dim();
    log.truth.columns = truth_columns;
    for (size_t k = 0; k < sim.t.size(); ++k) {
      Eigen::VectorXd x = Eigen::VectorXd::Constant(log.truth.dim, NAN);
      for (int c : truth_columns) x[c] = sim.x[k][c];
      log.truth.t.push_back(sim.t[k]);
      log.truth.x.push_back(x);
      log.truth.lines.push_back(static_cast<int>(k) + 2);
    }
  }
  return log;
}

CalibratorOptions Quiet() {
  CalibratorOptions o;
  o.progress = nullptr;  // no progress lines
  return o;
}

const CalibratedParameter& Find(const CalibrationResult& r,
                                const std::string& name) {
  for (const CalibratedParameter& p : r.parameters) {
    if (p.name == name) return p;
  }
  ADD_FAILURE() << "no parameter " << name;
  static CalibratedParameter none;
  return none;
}

// cv, three beacons: a gnss receiver with an offset, one beacon with an offset
// and a scale, a speed encoder with a scale. Loose priors. The vehicle keeps
// moving and stays far from the beacons: a speed |v| or a range through zero
// has a kink, where the solver only crawls (a different test).
const char kBeacons[] = R"(
state: cv
motion: {q: 0.05}
prior:
  t: 0.0
  mean: [0, 0, 4, 2]
  std: [2, 2, 0.3, 0.3]
sensors:
  gnss:
    type: gnss_position
    std: [1.0, 1.0]
    bias: {model: constant, prior_std: [10, 10]}
  b0:
    type: range
    position: [150, -80]
    std: [0.3]
    bias: {model: constant, prior_std: [5]}
    scale: {model: constant, prior_std: [0.5]}
    rate: 2
  b1:
    type: range
    position: [-50, 120]
    std: [0.3]
    rate: 2
  b2:
    type: range
    position: [250, 200]
    std: [0.3]
    rate: 2
  wheel:
    type: speed
    std: [0.05]
    scale: {model: constant, prior_std: [0.5]}
    rate: 2
)";
const std::map<std::string, std::vector<double>> kBeaconTruth = {
    {"gnss", {1.5, -2.0}},
    {"b0", {0.6}},
    {"b0:scale", {0.03}},
    {"wheel:scale", {-0.02}}};

// ct with a truth of position and heading: the odometry of docs/plaza2.md
// (distance with a scale, heading change with a bias rate and a scale) and a
// beacon with an offset and a scale.
const char kOdometry[] = R"(
state: ct
motion: {q_speed: 0.1, q_turn_rate: 0.01}
prior:
  t: 0.0
  mean: [0, 0, 3, 0.5, 0.0]
  std: [0.5, 0.5, 0.5, 0.1, 0.05]
sensors:
  wheel:
    type: distance
    std: [0.01]
    scale: {model: constant, prior_std: [0.5]}
    rate: 10
  heading:
    type: heading_change
    std: [0.005]
    bias: {model: constant, prior_std: [0.1]}
    scale: {model: constant, prior_std: [0.5]}
    rate: 10
  b0:
    type: range
    position: [30, 0]
    std: [0.5]
    bias: {model: constant, prior_std: [5]}
    scale: {model: constant, prior_std: [0.5]}
    rate: 2
  b1:
    type: range
    position: [0, 40]
    std: [0.5]
    rate: 2
)";
const std::map<std::string, std::vector<double>> kOdometryTruth = {
    {"wheel:scale", {0.02}},
    {"heading", {-0.007}},
    {"heading:scale", {-0.015}},
    {"b0", {0.3}},
    {"b0:scale", {0.07}}};

double TrueValue(const std::map<std::string, std::vector<double>>& truth,
                 const CalibratedParameter& p, int component) {
  return truth.at(p.sensor + (p.is_scale ? ":scale" : ""))[component];
}

struct Coverage {
  int inside = 0;
  int total = 0;
  double sum_z2 = 0.0;
};

// Over 50 seeds: every estimate within 3 reported std at least 95 % of the
// time, and the normalised squared errors average about 1 (the std is
// neither too small nor too large).
void CheckCoverage(const char* yaml,
                   const std::map<std::string, std::vector<double>>& truth,
                   double duration, const std::vector<int>& truth_columns) {
  const fgs::Setup setup = Parse(yaml);
  const fgs::Setup truth_setup = WithTrueValues(setup, truth);
  constexpr int kSeeds = 50;
  std::map<std::string, Coverage> coverage;
  Coverage all;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    std::vector<CalibrationLog> logs = {
        SimulatedLog(truth_setup, duration, 1000 + seed, truth_columns)};
    CalibrationResult result;
    const Status s = Calibrate(setup, logs, Quiet(), &result);
    ASSERT_TRUE(s.ok()) << "seed " << seed << ": " << s.message();
    for (const CalibratedParameter& p : result.parameters) {
      ASSERT_TRUE(p.written) << p.name;
      for (int i = 0; i < p.value.size(); ++i) {
        const double z =
            (p.value[i] - TrueValue(truth, p, i)) / std::sqrt(p.cov(i, i));
        const std::string key = p.name + "[" + std::to_string(i) + "]";
        for (Coverage* c : {&coverage[key], &all}) {
          c->inside += std::abs(z) <= 3.0;
          ++c->total;
          c->sum_z2 += z * z;
        }
      }
    }
  }
  for (const auto& [key, c] : coverage) {
    EXPECT_GE(c.inside, 0.95 * c.total)
        << key << ": " << c.inside << " of " << c.total;
    std::printf("  %-28s within 3 std: %d/%d, mean z^2 %.3f\n", key.c_str(),
                c.inside, c.total, c.sum_z2 / c.total);
  }
  // 250 (or so) z^2 values: their mean has a std of about 0.09 if honest.
  const double mean_z2 = all.sum_z2 / all.total;
  EXPECT_GT(mean_z2, 0.65);
  EXPECT_LT(mean_z2, 1.5);
}

TEST(Calibrator, EstimatesWithinThreeStdOverFiftySeedsWithoutTruth) {
  CheckCoverage(kBeacons, kBeaconTruth, 60.0, {});
}

TEST(Calibrator, EstimatesWithinThreeStdOverFiftySeedsWithPartialTruth) {
  // Truth t,x1,x2,x4: speed and turn rate are estimated.
  CheckCoverage(kOdometry, kOdometryTruth, 40.0, {0, 1, 3});
}

TEST(Calibrator, StdShrinksAsLogsAreAdded) {
  const fgs::Setup setup = Parse(kBeacons);
  const fgs::Setup truth_setup = WithTrueValues(setup, kBeaconTruth);
  std::vector<CalibrationLog> pool;
  for (int i = 0; i < 4; ++i)
    pool.push_back(SimulatedLog(truth_setup, 60.0, 77 + i));
  std::map<int, CalibrationResult> results;
  for (int n : {1, 2, 4}) {
    std::vector<CalibrationLog> logs(pool.begin(), pool.begin() + n);
    const Status s = Calibrate(setup, logs, Quiet(), &results[n]);
    ASSERT_TRUE(s.ok()) << s.message();
  }
  for (const CalibratedParameter& p1 : results[1].parameters) {
    const CalibratedParameter& p2 = Find(results[2], p1.name);
    const CalibratedParameter& p4 = Find(results[4], p1.name);
    for (int i = 0; i < p1.value.size(); ++i) {
      const double s1 = std::sqrt(p1.cov(i, i));
      const double s2 = std::sqrt(p2.cov(i, i));
      const double s4 = std::sqrt(p4.cov(i, i));
      EXPECT_LT(s2, s1) << p1.name;
      EXPECT_LT(s4, s2) << p1.name;
      // About 1/sqrt(4) with four times the data (the priors are loose; the
      // trajectories, and so the information per log, differ).
      EXPECT_LT(s4 / s1, 0.8) << p1.name;
      EXPECT_GT(s4 / s1, 0.25) << p1.name;
    }
  }
}

// A fleet (docs/fleet.md): 100 logs of the beacon setup from seeds first,
// first + 1, ..., each with its own trajectory, calibrated on 2 threads:
// all 100 (key 100), the first 50 (key 50), and each quarter on its own
// (keys 0, 1, 2, 3: logs 1-25, 26-50, ...).
std::map<int, CalibrationResult> CalibrateFleet(int first) {
  const fgs::Setup setup = Parse(kBeacons);
  const fgs::Setup truth_setup = WithTrueValues(setup, kBeaconTruth);
  std::vector<CalibrationLog> fleet;
  for (int i = 0; i < 100; ++i) {
    fleet.push_back(SimulatedLog(truth_setup, 40.0, first + i));
  }
  CalibratorOptions options = Quiet();
  options.num_threads = 2;
  std::map<int, CalibrationResult> results;
  for (int key : {0, 1, 2, 3, 50, 100}) {
    const int begin = key < 4 ? 25 * key : 0;
    const int end = key < 4 ? begin + 25 : key;
    const std::vector<CalibrationLog> logs(fleet.begin() + begin,
                                           fleet.begin() + end);
    const Status s = Calibrate(setup, logs, options, &results[key]);
    EXPECT_TRUE(s.ok()) << key << ": " << s.message();
    EXPECT_TRUE(results[key].converged);
  }
  return results;
}

// Every offset and scale lies within 3 reported std of its truth, from 25,
// 50 and 100 logs. The std shrinks as 1/sqrt(logs): the information of the
// 100 logs is the sum of the four quarters' (1/std^2, to 10 %: the priors
// are loose), so with alike logs std_100 = std_25 / 2 (here within 0.4 to
// 0.6: a beacon's information depends much on each log's path). The
// wheel's speed scale is left to the next test.
TEST(Calibrator, FleetOfHundredLogsIsRightAndItsStdShrinksAsOneOverSqrtLogs) {
  std::map<int, CalibrationResult> results = CalibrateFleet(5000);
  int components = 0;
  for (const CalibratedParameter& p : results[100].parameters) {
    for (int i = 0; i < p.value.size(); ++i, ++components) {
      const double truth = TrueValue(kBeaconTruth, p, i);
      auto std_of = [&](int key) {
        return std::sqrt(Find(results[key], p.name).cov(i, i));
      };
      double quarters = 0.0;
      for (int q = 0; q < 4; ++q) quarters += 1.0 / std::pow(std_of(q), 2);
      const double s100 = std_of(100);
      EXPECT_NEAR(quarters * s100 * s100, 1.0, 0.1) << p.name;
      EXPECT_GT(s100 / std_of(0), 0.4) << p.name;
      EXPECT_LT(s100 / std_of(0), 0.6) << p.name;
      EXPECT_LT(std_of(50), std_of(0)) << p.name;
      EXPECT_LT(s100, std_of(50)) << p.name;
      std::printf(
          "  %-24s[%d] %+.5f +- %.5f (truth %+.5f); std 25/50/100 "
          "logs %.5f %.5f %.5f\n",
          p.name.c_str(), i, p.value[i], s100, truth, std_of(0), std_of(50),
          s100);
      if (p.name == "sensor 'wheel' scale") continue;
      for (int key : {0, 50, 100}) {
        const CalibratedParameter& q = Find(results[key], p.name);
        EXPECT_LE(std::abs(q.value[i] - truth), 3.0 * std::sqrt(q.cov(i, i)))
            << p.name << "[" << i << "], key " << key << ": " << q.value[i]
            << " +- " << std::sqrt(q.cov(i, i)) << ", truth " << truth;
      }
    }
  }
  EXPECT_EQ(components, 5);
}

// The joint maximum's speed scale is biased high by about 0.3 of its std per
// log (a Neyman-Scott effect, and |v|'s curvature; solver/scale_log_det.h),
// which a fleet makes plain: on these three blocks of 100 seeds the wheel
// scale came out +0.00068, +0.00062 and +0.00033 off (3.8, 3.6 and 1.9
// std). The scales' marginal likelihood (--marginal_scales) with the rows'
// mean corrections puts every estimate within 3 std of the truth on each
// block, and the wheel scale's z over the three blocks averages within
// 3 / sqrt(3) of zero (measured: +0.73, +0.64, -1.29; with the log det
// term alone +2.60, +2.44, +0.61, whose mean 1.88 fails).
TEST(Calibrator, FleetSpeedScaleIsWithinThreeStdByTheMarginalLikelihood) {
  const fgs::Setup setup = Parse(kBeacons);
  const fgs::Setup truth_setup = WithTrueValues(setup, kBeaconTruth);
  CalibratorOptions options = Quiet();
  options.num_threads = 2;
  options.scale_log_det = true;
  double wheel_z_sum = 0.0;
  for (int first : {5000, 7000, 9000}) {
    std::vector<CalibrationLog> fleet;
    for (int i = 0; i < 100; ++i) {
      fleet.push_back(SimulatedLog(truth_setup, 40.0, first + i));
    }
    CalibrationResult result;
    const Status s = Calibrate(setup, fleet, options, &result);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_TRUE(result.converged);
    for (const CalibratedParameter& p : result.parameters) {
      for (int i = 0; i < p.value.size(); ++i) {
        const double truth = TrueValue(kBeaconTruth, p, i);
        EXPECT_LE(std::abs(p.value[i] - truth), 3.0 * std::sqrt(p.cov(i, i)))
            << "seeds from " << first << ": " << p.name << "[" << i
            << "] = " << p.value[i] << " +- " << std::sqrt(p.cov(i, i))
            << ", truth " << truth;
        if (p.name == "sensor 'wheel' scale") {
          wheel_z_sum += (p.value[i] - truth) / std::sqrt(p.cov(i, i));
        }
      }
    }
  }
  EXPECT_LE(std::abs(wheel_z_sum / 3.0), 3.0 / std::sqrt(3.0))
      << "the wheel scale's mean z over three fleets";
}

// A linear problem (cv, gnss): one receiver without offset, one with. For
// logs that share only the offset, the joint posterior's information is the
// sum of the single-log posteriors' minus the prior's counted too often:
//   Sigma^-1 = sum_i Sigma_i^-1 - (n - 1) P0^-1,
//   Sigma^-1 mu = sum_i Sigma_i^-1 mu_i - (n - 1) P0^-1 mu0,
// exactly. It fails if the offset were not one block shared by the logs, if
// its prior were counted once per log, or if the marginal covariance were
// not the trajectories-marginalised one.
// --threads: the logs are started, and their parts of every linearisation,
// evaluation and factorisation run, on several threads; each log's part is
// its own and the parts are summed in log order, so every value, covariance,
// noise estimate and iteration count is the same, bit for bit. One log has
// a truth, so that the logs differ in their blocks' shapes too.
TEST(Calibrator, ThreadCountDoesNotChangeTheAnswer) {
  const fgs::Setup setup = Parse(kBeacons);
  const fgs::Setup truth_setup = WithTrueValues(setup, kBeaconTruth);
  std::vector<CalibrationLog> logs;
  for (int i = 0; i < 5; ++i) {
    logs.push_back(
        SimulatedLog(truth_setup, 40.0 + 5 * i, 60 + i,
                     i == 2 ? std::vector<int>{0, 1} : std::vector<int>{}));
  }
  CalibratorOptions options = Quiet();
  options.estimate_noise = true;
  CalibrationResult serial;
  ASSERT_TRUE(Calibrate(setup, logs, options, &serial).ok());
  ASSERT_EQ(serial.parameters.size(), 4u);  // gnss, b0 and its scale, wheel
  ASSERT_GT(serial.noise_rounds, 1);
  for (int threads : {2, 3, 8}) {
    SCOPED_TRACE(std::to_string(threads) + " threads");
    options.num_threads = threads;
    CalibrationResult r;
    ASSERT_TRUE(Calibrate(setup, logs, options, &r).ok());
    EXPECT_EQ(r.iterations, serial.iterations);
    EXPECT_EQ(r.solves, serial.solves);
    EXPECT_EQ(r.noise_rounds, serial.noise_rounds);
    EXPECT_EQ(r.final_cost, serial.final_cost);
    ASSERT_EQ(r.parameters.size(), serial.parameters.size());
    for (size_t i = 0; i < r.parameters.size(); ++i) {
      EXPECT_TRUE(r.parameters[i].value == serial.parameters[i].value)
          << r.parameters[i].name;
      EXPECT_TRUE(r.parameters[i].cov == serial.parameters[i].cov)
          << r.parameters[i].name;
      EXPECT_TRUE(r.parameters[i].logs_std == serial.parameters[i].logs_std)
          << r.parameters[i].name;
    }
    ASSERT_EQ(r.noise.size(), serial.noise.size());
    for (size_t s = 0; s < r.noise.size(); ++s) {
      EXPECT_TRUE(r.noise[s].new_R == serial.noise[s].new_R) << s;
    }
    EXPECT_EQ(r.fit.Lines(), serial.fit.Lines());
    EXPECT_EQ(SetupToYaml(r.setup), SetupToYaml(serial.setup));
  }
}

TEST(Calibrator, LogsWithDifferentTrajectoriesShareOneCalibration) {
  // A loose start: each log's trajectory heads its own way.
  const std::string yaml = R"(
state: cv
motion: {q: 0.5}
prior:
  t: 0.0
  mean: [0, 0, 0, 0]
  std: [3, 3, 3, 3]
sensors:
  ref:
    type: gnss_position
    std: [2.0, 2.0]
  rx:
    type: gnss_position
    R: [[1.0, 0.3], [0.3, 0.5]]
    bias: {model: constant, prior_std: [4, 4]}
)";
  const fgs::Setup setup = Parse(yaml);
  const fgs::Setup truth_setup = WithTrueValues(setup, {{"rx", {2.0, -1.0}}});
  std::vector<CalibrationLog> logs;
  for (int i = 0; i < 3; ++i)
    logs.push_back(SimulatedLog(truth_setup, 30.0 + 10 * i, 500 + i));
  CalibrationResult joint;
  ASSERT_TRUE(Calibrate(setup, logs, Quiet(), &joint).ok());
  const CalibratedParameter& pj = Find(joint, "sensor 'rx' bias");
  Eigen::MatrixXd info = Eigen::MatrixXd::Zero(2, 2);
  Eigen::VectorXd info_mean = Eigen::VectorXd::Zero(2);
  for (int i = 0; i < 3; ++i) {
    CalibrationResult single;
    ASSERT_TRUE(Calibrate(setup, {logs[i]}, Quiet(), &single).ok());
    const CalibratedParameter& p = Find(single, "sensor 'rx' bias");
    const Eigen::MatrixXd li = p.cov.inverse();
    info += li;
    info_mean += li * p.value;
    // One log's answer is less certain than the joint one.
    EXPECT_GT(p.cov(0, 0), pj.cov(0, 0));
  }
  const Eigen::MatrixXd prior_info =
      (16.0 * Eigen::MatrixXd::Identity(2, 2)).inverse();
  info -= 2.0 * prior_info;  // the prior mean is zero
  const Eigen::MatrixXd expected_cov = info.inverse();
  const Eigen::VectorXd expected_mean = expected_cov * info_mean;
  EXPECT_NEAR((expected_cov - pj.cov).norm() / pj.cov.norm(), 0.0, 1e-6);
  EXPECT_NEAR((expected_mean - pj.value).norm(), 0.0,
              1e-6 * std::sqrt(pj.cov.trace()));
  // And it is right: within 3 std of the truth.
  EXPECT_LT(std::abs(pj.value[0] - 2.0), 3.0 * std::sqrt(pj.cov(0, 0)));
  EXPECT_LT(std::abs(pj.value[1] + 1.0), 3.0 * std::sqrt(pj.cov(1, 1)));
  // The calibrated setup carries one value and cov for it.
  const ParameterSpec& out =
      joint.setup.sensors[joint.setup.FindSensor("rx")].bias;
  EXPECT_TRUE(out.has_value && out.has_prior && out.cov_given);
  EXPECT_NEAR((out.value - pj.value).norm(), 0.0, 1e-12);
}

const char kGnssOnly[] = R"(
state: cv
motion: {q: 0.5}
prior:
  t: 0.0
  mean: [0, 0, 3, 1]
  std: [2, 2, 1, 1]
sensors:
  gnss:
    type: gnss_position
    std: [1.0, 1.0]
    bias: {model: constant%s}
)";

std::string GnssOnly(const std::string& bias_extra) {
  char buf[512];
  std::snprintf(buf, sizeof(buf), kGnssOnly, bias_extra.c_str());
  return buf;
}

TEST(Calibrator, GnssOffsetWithoutOtherAbsoluteSensorFailsByName) {
  // The only absolute sensor and no truth: nothing but the start prior ties
  // the positions, so nothing can tell an offset from a shifted trajectory.
  for (const std::string& extra :
       {std::string(""), std::string(", prior_std: [5, 5]")}) {
    const fgs::Setup setup = Parse(GnssOnly(extra));
    const fgs::Setup truth_setup =
        WithTrueValues(setup, {{"gnss", {3.0, -2.0}}});
    std::vector<CalibrationLog> logs = {SimulatedLog(truth_setup, 30.0, 9)};
    CalibrationResult result;
    const Status s = Calibrate(setup, logs, Quiet(), &result);
    ASSERT_FALSE(s.ok()) << extra;
    EXPECT_NE(s.message().find("sensor 'gnss' bias is not observable"),
              std::string::npos)
        << s.message();
    // Allowed: the rest is written, this one is flagged.
    CalibratorOptions allow = Quiet();
    allow.allow_unobservable = true;
    ASSERT_TRUE(Calibrate(setup, logs, allow, &result).ok());
    ASSERT_EQ(result.unobservable.size(), 1u);
    EXPECT_FALSE(Find(result, "sensor 'gnss' bias").observable);
  }
}

TEST(Calibrator, GnssOffsetWithTruthIsObservableAndRight) {
  const fgs::Setup setup = Parse(GnssOnly(""));
  const fgs::Setup truth_setup = WithTrueValues(setup, {{"gnss", {3.0, -2.0}}});
  std::vector<CalibrationLog> logs = {
      SimulatedLog(truth_setup, 30.0, 9, {0, 1})};
  CalibrationResult result;
  const Status s = Calibrate(setup, logs, Quiet(), &result);
  ASSERT_TRUE(s.ok()) << s.message();
  const CalibratedParameter& p = Find(result, "sensor 'gnss' bias");
  // 30 rows of std 1 against known positions: exactly R / 30.
  EXPECT_NEAR(p.cov(0, 0), 1.0 / 30.0, 1e-9);
  EXPECT_NEAR(p.cov(1, 1), 1.0 / 30.0, 1e-9);
  EXPECT_LT(std::abs(p.value[0] - 3.0), 3.0 * std::sqrt(p.cov(0, 0)));
  EXPECT_LT(std::abs(p.value[1] + 2.0), 3.0 * std::sqrt(p.cov(1, 1)));
}

// A radar fixes the trajectory; the gnss offset is calibrated from one log
// in which every 20th gnss row is 30 m off in x (a multipath jump).
TEST(Calibrator, GateKeepsGrossErrorsOutOfTheCalibration) {
  const fgs::Setup setup = Parse(R"(
state: cv
motion: {q: 0.1}
prior:
  t: 0.0
  mean: [40, -30, -2, 3]
  std: [5, 5, 2, 2]
sensors:
  radar:
    type: range_bearing
    std: [0.5, 0.01]
    rate: 2
  gnss:
    type: gnss_position
    std: [1.0, 1.0]
    bias: {model: constant, prior_std: [10, 10]}
)");
  const int gnss = setup.FindSensor("gnss");
  const fgs::Setup truth_setup = WithTrueValues(setup, {{"gnss", {3.0, -2.0}}});
  CalibrationLog log = SimulatedLog(truth_setup, 200.0, 31);
  std::vector<int> corrupted;  // lines
  int gnss_rows = 0;
  for (Measurement& m : log.rows) {
    if (m.sensor != gnss || ++gnss_rows % 20 != 0) continue;
    m.y[0] += 30.0;
    corrupted.push_back(m.line);
  }
  ASSERT_GE(corrupted.size(), 9u);

  fgs::Setup gated_setup = setup;
  gated_setup.sensors[gnss].gate = 0.999;
  CalibrationResult with_gate, without;
  Status s = Calibrate(gated_setup, {log}, Quiet(), &with_gate);
  ASSERT_TRUE(s.ok()) << s.message();
  s = Calibrate(setup, {log}, Quiet(), &without);
  ASSERT_TRUE(s.ok()) << s.message();

  // Every corrupted row is gated, and of the ~190 clean ones (0.1 % each)
  // at most a couple; they are reported by log line.
  EXPECT_EQ(without.gated.total(), 0);
  ASSERT_EQ(with_gate.gated.per_sensor()[gnss],
            static_cast<int64_t>(with_gate.gated.rows().size()));
  EXPECT_EQ(with_gate.gated.total(),
            static_cast<int64_t>(with_gate.gated.rows().size()));
  int hits = 0;
  for (const auto& g : with_gate.gated.rows()) {
    EXPECT_EQ(g.sensor, gnss);
    EXPECT_EQ(g.source, 0);
    EXPECT_GT(g.nis, g.threshold);
    hits += std::count(corrupted.begin(), corrupted.end(), g.line) > 0;
  }
  EXPECT_EQ(hits, static_cast<int>(corrupted.size()));
  EXPECT_LE(with_gate.gated.rows().size(), corrupted.size() + 2);

  // With the gate the offset is right within 3 std; without it, 5 % of
  // 30 m pulls x by about 1.5 m, many std.
  const CalibratedParameter& g = Find(with_gate, "sensor 'gnss' bias");
  const CalibratedParameter& u = Find(without, "sensor 'gnss' bias");
  EXPECT_LT(std::abs(g.value[0] - 3.0), 3.0 * std::sqrt(g.cov(0, 0)));
  EXPECT_LT(std::abs(g.value[1] + 2.0), 3.0 * std::sqrt(g.cov(1, 1)));
  EXPECT_GT(std::abs(u.value[0] - 3.0), 5.0 * std::sqrt(u.cov(0, 0)));
}

TEST(Calibrator, AllowUnobservableLeavesAParameterWithoutPriorUnwritten) {
  // A beacon that no log sees cannot be calibrated; the others are.
  std::string yaml = kBeacons;
  yaml += R"(
  b9:
    type: range
    position: [5, 5]
    std: [0.3]
    bias: {model: constant}
)";
  const fgs::Setup setup = Parse(yaml);
  fgs::Setup truth_setup = WithTrueValues(setup, kBeaconTruth);
  std::vector<CalibrationLog> logs = {SimulatedLog(truth_setup, 30.0, 4)};
  // Drop b9's rows.
  const int b9 = setup.FindSensor("b9");
  std::vector<Measurement> kept;
  for (const Measurement& m : logs[0].rows) {
    if (m.sensor != b9) kept.push_back(m);
  }
  logs[0].rows = kept;
  CalibrationResult result;
  Status s = Calibrate(setup, logs, Quiet(), &result);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("sensor 'b9' bias is not observable"),
            std::string::npos)
      << s.message();
  CalibratorOptions allow = Quiet();
  allow.allow_unobservable = true;
  ASSERT_TRUE(Calibrate(setup, logs, allow, &result).ok());
  EXPECT_FALSE(result.setup.sensors[b9].bias.has_value);  // still to estimate
  EXPECT_TRUE(result.setup.sensors[setup.FindSensor("gnss")].bias.has_value);
}

// Written, read back and applied: a gnss offset learned with a truth shifts
// the smoothed positions of a new log by that offset, and its uncertainty
// widens their covariance.
TEST(Calibrator, CalibratedSetupRoundTripsIntoSmoothLog) {
  const fgs::Setup setup = Parse(GnssOnly(""));
  const Eigen::Vector2d offset(3.0, -2.0);
  const fgs::Setup truth_setup =
      WithTrueValues(setup, {{"gnss", {offset[0], offset[1]}}});
  std::vector<CalibrationLog> training = {
      SimulatedLog(truth_setup, 60.0, 21, {0, 1}),
      SimulatedLog(truth_setup, 60.0, 22, {0, 1})};
  CalibrationResult result;
  ASSERT_TRUE(Calibrate(setup, training, Quiet(), &result).ok());
  const std::string path = MakeTempDir() + "/calibrated.yaml";
  ASSERT_TRUE(WriteCalibratedSetup(path, result).ok());
  fgs::Setup calibrated;
  const Status loaded = LoadSetup(path, &calibrated);
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  const ParameterSpec& bias = calibrated.sensors[0].bias;
  const CalibratedParameter& p = Find(result, "sensor 'gnss' bias");
  ASSERT_TRUE(bias.has_value && bias.has_prior && bias.cov_given);
  EXPECT_TRUE(bias.estimated());  // a prior, not held fixed
  EXPECT_NEAR((bias.value - p.value).norm(), 0.0, 1e-15);
  EXPECT_NEAR((bias.prior_cov - p.cov).norm(), 0.0, 1e-15);

  // A new log, smoothed with the calibration and with no bias at all.
  fgs::Setup uncalibrated = setup;
  uncalibrated.sensors[0].bias = ParameterSpec();
  Simulation sim;
  ASSERT_TRUE(Simulate(truth_setup, 60.0, 99, &sim).ok());
  SmootherOptions options;
  SmootherResult with, without;
  ASSERT_TRUE(SmoothLog(calibrated, sim.rows, "new.csv", options, &with).ok());
  ASSERT_TRUE(
      SmoothLog(uncalibrated, sim.rows, "new.csv", options, &without).ok());
  ASSERT_EQ(with.t.size(), without.t.size());
  Eigen::Vector2d shift = Eigen::Vector2d::Zero();
  double err_with = 0.0, err_without = 0.0;
  for (size_t k = 0; k < with.t.size(); ++k) {
    shift += (without.x[k] - with.x[k]).head<2>();
    err_with += (with.x[k] - sim.x[k]).head<2>().squaredNorm();
    err_without += (without.x[k] - sim.x[k]).head<2>().squaredNorm();
    // The offset's uncertainty is carried into every position.
    EXPECT_GT(with.P[k](0, 0), without.P[k](0, 0));
  }
  shift /= static_cast<double>(with.t.size());
  // The learned offset (not the true one) is what is applied; the start
  // prior pulls a little against it.
  EXPECT_NEAR(shift[0], p.value[0], 0.1);
  EXPECT_NEAR(shift[1], p.value[1], 0.1);
  EXPECT_LT(err_with, 0.2 * err_without);
}

// R re-estimated by expectation-maximisation: right on average although the
// residuals alone are much smaller than R (the trajectory absorbs part of
// the noise), and a full R comes back with its correlation.
TEST(Calibrator, EstimateNoiseRecoversRWithDegreesOfFreedomCorrection) {
  const std::string yaml = R"(
state: cv
motion: {q: 0.3}
prior:
  t: 0.0
  mean: [0, 0, 8, 4]
  std: [2, 2, 0.3, 0.3]
sensors:
  gnss:
    type: gnss_position
    std: [1.0, 1.0]
    rate: 2
  wheel:
    type: speed
    std: [0.3]
    scale: {model: constant, prior_std: [0.5]}
    rate: 2
)";
  const fgs::Setup setup = Parse(yaml);
  Eigen::Matrix2d true_r;
  true_r << 0.25, 0.1, 0.1, 0.36;
  fgs::Setup truth_setup = WithTrueValues(setup, {{"wheel:scale", {0.05}}});
  truth_setup.sensors[0].R = true_r;
  truth_setup.sensors[1].R = Eigen::MatrixXd::Constant(1, 1, 0.01);
  CalibratorOptions options = Quiet();
  options.estimate_noise = true;
  constexpr int kSeeds = 10;
  Eigen::Matrix2d mean_r = Eigen::Matrix2d::Zero();
  double mean_residual_part = 0.0, mean_wheel = 0.0, wheel_dof = 0.0;
  int rounds = 0;
  for (int seed = 0; seed < kSeeds; ++seed) {
    std::vector<CalibrationLog> logs = {
        SimulatedLog(truth_setup, 100.0, 300 + seed),
        SimulatedLog(truth_setup, 100.0, 400 + seed)};
    CalibrationResult result;
    const Status s = Calibrate(setup, logs, options, &result);
    ASSERT_TRUE(s.ok()) << s.message();
    ASSERT_EQ(result.noise.size(), 2u);
    const NoiseEstimate& g = result.noise[0];
    ASSERT_TRUE(g.updated) << g.note;
    mean_r += g.new_R / kSeeds;
    mean_residual_part += g.residual_part(0, 0) / kSeeds;
    mean_wheel += result.noise[1].new_R(0, 0) / kSeeds;
    wheel_dof += result.noise[1].dof / kSeeds;
    rounds += result.noise_rounds;
    // Written as the new R.
    EXPECT_NEAR((result.setup.sensors[0].R - g.new_R).norm(), 0.0, 1e-15);
    EXPECT_GT(g.effective_parameters, 0.0);
  }
  // 10 x 400 rows: the mean's relative std is about 2 %.
  EXPECT_NEAR(mean_r(0, 0), 0.25, 0.25 * 0.08);
  EXPECT_NEAR(mean_r(1, 1), 0.36, 0.36 * 0.08);
  EXPECT_NEAR(mean_r(0, 1), 0.1, 0.02);
  // The speed rows mostly pin the velocity (few degrees of freedom left):
  // 3 std of the mean of kSeeds estimates with about wheel_dof each.
  EXPECT_NEAR(mean_wheel, 0.01,
              0.01 * 3.0 * std::sqrt(2.0 / (kSeeds * wheel_dof)));
  // Without the correction R would come out clearly too small.
  EXPECT_LT(mean_residual_part, 0.9 * 0.25);
  std::printf(
      "  gnss R: %.4f %.4f %.4f (residuals alone: %.4f), wheel R %.5f (dof "
      "%.0f), %.1f rounds\n",
      mean_r(0, 0), mean_r(0, 1), mean_r(1, 1), mean_residual_part, mean_wheel,
      wheel_dof, static_cast<double>(rounds) / kSeeds);
}

// Progress (CalibratorOptions::progress): with a period of 0 every update is
// a line, "[ELAPSED s] PHASE: DETAIL": the logs as they are started, and the
// solver's iterations with their cost.
TEST(Calibrator, ProgressReportsTheLogsAndEverySolverIteration) {
  const fgs::Setup setup = Parse(GnssOnly(""));
  const fgs::Setup truth_setup = WithTrueValues(setup, {{"gnss", {3.0, -2.0}}});
  const std::vector<CalibrationLog> logs = {
      SimulatedLog(truth_setup, 20.0, 41, {0, 1}),
      SimulatedLog(truth_setup, 20.0, 42, {0, 1})};
  std::vector<std::string> lines;
  Progress progress([&](const std::string& line) { lines.push_back(line); },
                    0.0);
  CalibratorOptions options;
  options.progress = &progress;
  CalibrationResult result;
  const Status s = Calibrate(setup, logs, options, &result);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_GT(result.iterations, 0);
  int started = 0, iterations = 0;
  for (const std::string& line : lines) {
    EXPECT_EQ(line.rfind("[", 0), 0u) << line;
    EXPECT_NE(line.find(" s] "), std::string::npos) << line;
    if (line.find("starting the logs: ") != std::string::npos) ++started;
    if (line.find(": iteration ") != std::string::npos) {
      ++iterations;
      EXPECT_NE(line.find(", cost "), std::string::npos) << line;
    }
  }
  EXPECT_GE(started, 2);  // at least one line per log
  EXPECT_GE(iterations, 1);
  // Without a sink nothing is printed, and the result is the same.
  Progress silent;
  options.progress = &silent;
  CalibrationResult quiet;
  ASSERT_TRUE(Calibrate(setup, logs, options, &quiet).ok());
  ASSERT_EQ(quiet.parameters.size(), result.parameters.size());
  for (size_t i = 0; i < quiet.parameters.size(); ++i) {
    EXPECT_EQ(quiet.parameters[i].value, result.parameters[i].value);
  }
}

// --- The program -----------------------------------------------------------

struct Files {
  std::string dir, setup, log, truth, out;
};

// A gnss-only cv scenario (offset observable with the truth) as files.
Files WriteScenario(const std::string& truth_text = "") {
  Files f;
  f.dir = MakeTempDir();
  f.setup = f.dir + "/setup.yaml";
  f.log = f.dir + "/log.csv";
  f.truth = f.dir + "/truth.csv";
  f.out = f.dir + "/calibrated.yaml";
  const fgs::Setup setup = Parse(GnssOnly(""));
  WriteText(f.setup, GnssOnly(""));
  Simulation sim;
  EXPECT_TRUE(
      Simulate(WithTrueValues(setup, {{"gnss", {3.0, -2.0}}}), 20.0, 5, &sim)
          .ok());
  EXPECT_TRUE(WriteLog(f.log, setup, sim.rows).ok());
  if (truth_text.empty()) {
    std::string t = "t,x1,x2\n";
    for (size_t k = 0; k < sim.t.size(); ++k) {
      char line[128];
      std::snprintf(line, sizeof(line), "%.17g,%.17g,%.17g\n", sim.t[k],
                    sim.x[k][0], sim.x[k][1]);
      t += line;
    }
    WriteText(f.truth, t);
  } else {
    WriteText(f.truth, truth_text);
  }
  return f;
}

int Lines(const std::string& text) {
  int n = 0;
  for (char c : text) n += c == '\n';
  return n;
}

TEST(FgsCalibrate, WritesASetupThatFgsSmoothReads) {
  const Files f = WriteScenario();
  const auto r = RunProgram("fgs_calibrate",
                            "--setup=" + f.setup + " --logs=" + f.log +
                                " --truths=" + f.truth + " --out=" + f.out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("sensor 'gnss' bias:"), std::string::npos) << r.out;
  // Progress lines (core/progress.h) come at most every two seconds,
  // "fgs_calibrate: [ELAPSED s] PHASE: DETAIL": a run this short may print
  // none, and nothing else (no warning, no error) goes to stderr.
  std::istringstream err(r.err);
  for (std::string line; std::getline(err, line);) {
    EXPECT_EQ(line.rfind("fgs_calibrate: [", 0), 0u) << line;
    EXPECT_NE(line.find(" s] "), std::string::npos) << line;
  }
  // --quiet: none at all.
  const auto q = RunProgram("fgs_calibrate",
                            "--setup=" + f.setup + " --logs=" + f.log +
                                " --truths=" + f.truth + " --out=" + f.dir +
                                "/quiet.yaml --quiet");
  ASSERT_EQ(q.exit_code, 0) << q.err;
  EXPECT_TRUE(q.err.empty()) << q.err;
  const auto s =
      RunProgram("fgs_smooth", "--setup=" + f.out + " --log=" + f.log +
                                   " --out=" + f.dir + "/est.csv");
  EXPECT_EQ(s.exit_code, 0) << s.err;
  // The smoother estimates the offset from its prior, the calibration.
  EXPECT_NE(s.out.find("gnss:"), std::string::npos) << s.out;
}

TEST(FgsCalibrate, UnobservableOffsetFailsByNameAndWritesNothing) {
  const Files f = WriteScenario();
  // The progress lines (glog INFO, live) come before the verdict; the error
  // is the last line, and with --quiet the only one.
  const std::string args =
      "--setup=" + f.setup + " --logs=" + f.log + " --out=" + f.out;
  auto r = RunProgram("fgs_calibrate", args);
  EXPECT_NE(r.exit_code, 0);
  const size_t last = r.err.rfind('\n', r.err.size() - 2);
  const std::string last_line =
      r.err.substr(last == std::string::npos ? 0 : last + 1);
  EXPECT_EQ(last_line.find(
                "fgs_calibrate: error: sensor 'gnss' bias is not observable"),
            0u)
      << r.err;
  EXPECT_FALSE(FileExists(f.out));
  r = RunProgram("fgs_calibrate", args + " --quiet");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("sensor 'gnss' bias is not observable"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  EXPECT_FALSE(FileExists(f.out));
  r = RunProgram("fgs_calibrate", "--setup=" + f.setup + " --logs=" + f.log +
                                      " --out=" + f.out +
                                      " --allow_unobservable");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(FileExists(f.out));
  EXPECT_NE(r.out.find("NOT OBSERVABLE"), std::string::npos) << r.out;
}

void ExpectOneLineError(const testing::RunResult& r, const std::string& where,
                        const std::string& out) {
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find(where), std::string::npos) << r.err;
  EXPECT_FALSE(FileExists(out));
}

TEST(FgsCalibrate, TruthThatStartsAfterTheLogIsAnErrorNamingItsFirstLine) {
  const Files f = WriteScenario("t,x1,x2\n5,0,0\n30,1,1\n");
  const auto r = RunProgram("fgs_calibrate",
                            "--setup=" + f.setup + " --logs=" + f.log +
                                " --truths=" + f.truth + " --out=" + f.out);
  ExpectOneLineError(r, f.truth + ":2: the truth starts at t=5", f.out);
}

TEST(FgsCalibrate, TruthThatEndsBeforeTheLogIsAnErrorNamingItsLastLine) {
  const Files f = WriteScenario("t,x1,x2\n0,0,0\n5,1,1\n10,2,2\n");
  const auto r = RunProgram("fgs_calibrate",
                            "--setup=" + f.setup + " --logs=" + f.log +
                                " --truths=" + f.truth + " --out=" + f.out);
  ExpectOneLineError(r, f.truth + ":4: the truth ends at t=10", f.out);
}

TEST(FgsCalibrate, TruthColumnNotInTheStateIsAnErrorNamingLineOne) {
  const Files f = WriteScenario("t,x1,x2,x5\n0,0,0,0\n30,1,1,1\n");
  const auto r = RunProgram("fgs_calibrate",
                            "--setup=" + f.setup + " --logs=" + f.log +
                                " --truths=" + f.truth + " --out=" + f.out);
  ExpectOneLineError(r, f.truth + ":1:", f.out);
  EXPECT_NE(r.err.find("x5"), std::string::npos) << r.err;
}

TEST(FgsCalibrate, MismatchedCountsOfLogsAndTruthsIsAnError) {
  const Files f = WriteScenario();
  const auto r = RunProgram(
      "fgs_calibrate", "--setup=" + f.setup + " --logs=" + f.log + "," + f.log +
                           " --truths=" + f.truth + " --out=" + f.out);
  ExpectOneLineError(r, "--truths names 1 file(s) but --logs names 2", f.out);
}

TEST(FgsCalibrate, SetupWithNothingToCalibrateIsAnError) {
  Files f = WriteScenario();
  std::string yaml = GnssOnly("");
  yaml = yaml.substr(0, yaml.find("    bias:"));
  WriteText(f.setup, yaml);
  const auto r = RunProgram("fgs_calibrate",
                            "--setup=" + f.setup + " --logs=" + f.log +
                                " --truths=" + f.truth + " --out=" + f.out);
  ExpectOneLineError(r, "asks for no calibration", f.out);
}

}  // namespace
}  // namespace fgs

namespace fgs {
namespace {

// The logs are read on the threads, and the fault reported is the first in
// the list's order, whichever thread finds one first: here a log with a bad
// value before a missing one, behind good logs.
TEST(Calibrator, LogsReadOnThreadsReportTheFirstFaultInListOrder) {
  const fgs::Setup setup = Parse(kBeacons);
  const std::string dir = MakeTempDir();
  const std::string good = "t,sensor,y1,y2\n0.5,gnss,1,2\n1.5,gnss,5,4\n";
  std::vector<std::string> paths;
  for (int i = 0; i < 6; ++i) {
    paths.push_back(dir + "/log" + std::to_string(i) + ".csv");
    WriteText(paths.back(), good);
  }
  WriteText(paths[3], "t,sensor,y1,y2\n0.5,gnss,1,2\n1.5,gnss,x,4\n");
  paths[4] = dir + "/missing.csv";
  for (int threads : {1, 2, 4}) {
    std::vector<CalibrationLog> logs;
    const Status s = LoadCalibrationLogs(setup, paths, {}, &logs, threads);
    ASSERT_FALSE(s.ok()) << threads;
    EXPECT_EQ(s.message().rfind(paths[3] + ":3:", 0), 0u)
        << threads << ": " << s.message();
  }
  paths.erase(paths.begin() + 3, paths.begin() + 5);
  std::vector<CalibrationLog> logs;
  ASSERT_TRUE(LoadCalibrationLogs(setup, paths, {}, &logs, 2).ok());
  ASSERT_EQ(logs.size(), 4u);
  for (size_t i = 0; i < logs.size(); ++i) {
    EXPECT_EQ(logs[i].path, paths[i]);
    EXPECT_EQ(logs[i].rows.size(), 2u);
  }
}

}  // namespace
}  // namespace fgs
