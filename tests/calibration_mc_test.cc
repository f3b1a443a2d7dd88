// Monte Carlo of the calibrator (solver/calibrator.h) without truths: over
// many seeds its estimates of constant biases and scales must be unbiased and
// its reported covariances honest.
//
// For each seed and each scalar component, z = (estimate - true) / std, std
// the reported posterior std. Under an unbiased estimator with an honest
// covariance the z over N independent seeds are ~ N(0, 1): their mean has
// std 1/sqrt(N) (required within 3/sqrt(N) of 0) and their sample std lies
// near 1 (required in [0.6, 1.5]: for N = 30 about -3 and +4 standard errors
// of a sample std, 1/sqrt(2N)). The true values are not drawn from the
// calibrator's priors but lie well inside them and the data dominate (the
// posterior std is a small fraction of the prior's), so the prior's pull
// toward 0 is a negligible part of a std (printed: std/prior std).
//
// (a) far_start (tests/hard_families.h, an independent simulator): gnss
//     offset, radar range and bearing offsets, wheel speed offset and scale,
//     one log per seed from its own start (~100 m off the prior's mean).
// (b) a ct vehicle with a wheel speed scale, simulated by fgs::Simulate with
//     the true scale 0.03 given as the scale's value. It guards a former bug:
//     the ct motion factor's position covariance depends on the speed, and
//     whitening by C(x) evaluated at the estimate let the solver lower the
//     cost by inflating the speed, which biased the scale (0.035..0.119 for a
//     true 0.03). The vehicle here is a car at ~10 m/s whose scale's
//     posterior std (~1e-3) is far smaller than such a bias.

#include <stdlib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "gtest/gtest.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/calibrator.h"
#include "tests/hard_families.h"

namespace fgs {
namespace {
// The calibrations here estimate scales by their marginal likelihood
// (solver/scale_log_det.h, --marginal_scales): the joint maximum, the
// default, is biased for speed sensors (see below).
CalibratorOptions MarginalScales() {
  CalibratorOptions o;
  o.scale_log_det = true;
  return o;
}
}  // namespace
namespace {

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
      .count();
}

// Mean and sample std.
struct Moments {
  double mean = NAN, std = NAN;
};
Moments MomentsOf(const std::vector<double>& v) {
  Moments m;
  if (v.size() < 2) return m;
  double s = 0;
  for (double x : v) s += x;
  m.mean = s / v.size();
  double ss = 0;
  for (double x : v) ss += (x - m.mean) * (x - m.mean);
  m.std = std::sqrt(ss / (v.size() - 1));
  return m;
}

// The z-scores of one scalar over the seeds must be ~ N(0, 1).
void ExpectStandardNormal(const std::string& what, const std::vector<double>& z,
                          int expected_count) {
  ASSERT_EQ(static_cast<int>(z.size()), expected_count) << what;
  const Moments m = MomentsOf(z);
  const double n = static_cast<double>(z.size());
  EXPECT_LE(std::abs(m.mean), 3.0 / std::sqrt(n))
      << what << ": mean z " << m.mean << " over " << z.size()
      << " seeds (biased)";
  EXPECT_GE(m.std, 0.6) << what << ": std of z " << m.std
                        << " (the reported std is too large)";
  EXPECT_LE(m.std, 1.5) << what << ": std of z " << m.std
                        << " (the reported std is too small)";
}

// ------------------------------------------------------------- (a) far_start

// "gnss.bias" -> (sensor "gnss", bias); "wheel.scale" -> (wheel, scale).
const CalibratedParameter* FindParameter(const CalibrationResult& r,
                                         const std::string& key) {
  const size_t dot = key.rfind('.');
  const std::string sensor = key.substr(0, dot);
  const bool is_scale = key.substr(dot + 1) == "scale";
  for (const CalibratedParameter& p : r.parameters) {
    if (p.sensor == sensor && p.is_scale == is_scale) return &p;
  }
  return nullptr;
}

// The scales' marginal likelihood (solver/scale_log_det.h) with the scaled
// rows' mean corrections, over 50 seeds. Measured (seeds from 200): mean z
// of the wheel's bias +0.20 and scale -0.18 (bound 0.42), every std z
// within 0.86..1.04, 196 of 196 pairs within 4 std, one seed not converged
// in 200 iterations (reported, and left out). The joint maximum (the
// default) gave +2.3 and -2.5 on 40 seeds: the speed's bias and scale form
// a weakly determined ridge, along which a larger scale shrinks the speed
// fluctuations the wheel resolves, and with them the motion prior's cost;
// the log det term alone left the bias at +0.50 (|v|'s curvature: the
// rows' mean exceeds |v^|).
TEST(CalibrationMonteCarlo, FarStartWithoutTruthIsUnbiasedAndHonest) {
  constexpr int kSeeds = 50;
  constexpr uint64_t kFirstSeed = 200;  // not 21, 22 (the shared cases)
  const auto start = std::chrono::steady_clock::now();
  std::map<std::string, std::vector<double>> z;  // "gnss.bias[0]" -> z
  std::map<std::string, double> max_std_ratio;   // posterior / prior std
  int pairs = 0, within = 0, used = 0, unconverged = 0;
  int scalars = 0, within_three = 0;  // each scalar estimate within 3 std
  for (int i = 0; i < kSeeds; ++i) {
    const testing::HardCase c = testing::MakeFarStartCase(kFirstSeed + i);
    SCOPED_TRACE(c.name);
    fgs::Setup setup;
    Status s = ParseSetup(c.setup_yaml, c.name + "/setup.yaml", &setup);
    ASSERT_TRUE(s.ok()) << s.message();
    char dir_template[] = "/tmp/fgs_calibration_mc_XXXXXX";
    ASSERT_NE(mkdtemp(dir_template), nullptr);
    const std::string dir = dir_template;
    const std::string log_path = dir + "/log.csv";
    {
      std::ofstream out(log_path, std::ios::binary);
      out << c.log_csv;
      ASSERT_TRUE(out.good()) << log_path;
    }
    CalibrationLog log;
    log.path = log_path;
    s = ReadLog(log_path, setup, &log.rows);
    std::remove(log_path.c_str());
    std::remove(dir.c_str());
    // (A range a little below zero near the radar is a reading: ReadLog
    // takes it, docs/formats.md.)
    ++used;
    ASSERT_TRUE(s.ok()) << s.message();
    CalibrationResult result;
    s = Calibrate(setup, {log}, MarginalScales(), &result);
    // A run that stops at the iteration ceiling says so (a failure, not a
    // wrong answer); at most one in 50 may.
    if (!s.ok() && s.message().find("did not converge") != std::string::npos) {
      ++unconverged;
      std::printf("  %s: %s\n", c.name.c_str(), s.message().c_str());
      continue;
    }
    EXPECT_TRUE(s.ok()) << s.message();
    if (!s.ok()) continue;
    EXPECT_TRUE(result.converged) << result.message;
    ASSERT_FALSE(c.true_values.empty());
    for (const auto& [key, truth] : c.true_values) {
      const CalibratedParameter* p = FindParameter(result, key);
      ASSERT_NE(p, nullptr) << "no calibrated " << key;
      ASSERT_EQ(p->value.size(), static_cast<int>(truth.size())) << key;
      bool ok = true;
      std::string line;
      for (size_t j = 0; j < truth.size(); ++j) {
        const double std = std::sqrt(p->cov(j, j));
        const double zj = (p->value[j] - truth[j]) / std;
        const std::string name = key + "[" + std::to_string(j) + "]";
        z[name].push_back(zj);
        if (p->has_prior) {
          max_std_ratio[name] = std::max(max_std_ratio[name],
                                         std / std::sqrt(p->prior_cov(j, j)));
        }
        if (!(std::abs(zj) <= 4.0)) ok = false;
        ++scalars;
        if (std::abs(zj) <= 3.0) ++within_three;
        char buf[160];
        std::snprintf(buf, sizeof(buf), " %.6g (true %.6g, std %.3g, z %.2f)",
                      p->value[j], truth[j], std, zj);
        line += buf;
      }
      ++pairs;
      if (ok) {
        ++within;
      } else {
        std::printf("  %s %s outside 4 std:%s\n", c.name.c_str(), key.c_str(),
                    line.c_str());
      }
    }
  }
  std::printf("  far_start: %d of %d (seed, value) pairs within 4 std\n",
              within, pairs);
  for (const auto& [name, v] : z) {
    const Moments m = MomentsOf(v);
    std::printf(
        "  %-15s mean z %+.3f (bound %.3f), std z %.3f, max std/prior "
        "std %.3f\n",
        name.c_str(), m.mean, 3.0 / std::sqrt(v.size()), m.std,
        max_std_ratio[name]);
  }
  std::printf("  %.1f s for %d seeds\n", Seconds(start), used);
  std::printf("  %d of %d estimates within 3 reported std\n", within_three,
              scalars);
  EXPECT_GE(within_three, static_cast<int>(std::ceil(0.95 * scalars)));
  EXPECT_GE(within, static_cast<int>(std::ceil(0.97 * pairs)))
      << pairs - within << " of " << pairs
      << " (seed, value) pairs outside 4 reported std (printed above)";
  // Six scalars: gnss.bias[0,1], radar.bias[0,1], wheel.bias[0],
  // wheel.scale[0].
  EXPECT_EQ(z.size(), 6u);
  EXPECT_EQ(used, kSeeds);
  EXPECT_LE(unconverged, 1);
  for (const auto& [name, v] : z) {
    ExpectStandardNormal(name, v, kSeeds - unconverged);
  }
}

// ---------------------------------------------------- (b) ct speed scale

// A car at about 10 m/s for 200 s: speed and turn rate slowly varying
// (q_speed 0.05: the speed stays positive; q_turn_rate 1e-4: turn rates of
// a few 0.1 rad/s at most), gyro and wheel speed at 10 Hz, gnss (2 m) at
// 1 Hz. The wheel's scale is estimated from a loose prior (std 0.1, the true
// 0.03 well inside it; the reported std is ~1e-3, so the prior's pull toward
// 0 is ~1e-4 of a std).
const char kCtSpeedScale[] = R"(
state: ct
motion: {q_speed: 0.05, q_turn_rate: 0.0001}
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
    scale: {model: constant, prior_std: [0.1]}
    rate: 10
  gnss:
    type: gnss_position
    std: [2.0, 2.0]
    rate: 1
)";

constexpr double kTrueScale = 0.03;
constexpr int kCtSeeds = 50;
constexpr uint64_t kCtFirstSeed = 300;
constexpr double kCtDuration = 200.0;

struct CtRuns {
  std::vector<double> z, estimates, stds;
  std::vector<std::string> failures;  // seeds whose calibration failed
  double seconds = 0.0;
};

// Simulated by fgs::Simulate with the scale's value set to the true value (a
// value without cov: docs/formats.md, fgs_simulate uses it as the truth),
// calibrated without truth from the setup above. Run once per program.
const CtRuns& CtSpeedScaleRuns() {
  static CtRuns* runs = nullptr;
  if (runs != nullptr) return *runs;
  runs = new CtRuns;
  const auto start = std::chrono::steady_clock::now();
  fgs::Setup setup;
  Status s = ParseSetup(kCtSpeedScale, "ct_speed_scale.yaml", &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  if (!s.ok()) return *runs;
  const int wheel = setup.FindSensor("wheel");
  fgs::Setup truth_setup = setup;
  ParameterSpec& scale = truth_setup.sensors[wheel].scale;
  scale.has_value = true;
  scale.value = Eigen::VectorXd::Constant(1, kTrueScale);
  scale.has_prior = false;
  scale.cov_given = false;
  scale.prior_cov = Eigen::MatrixXd();
  for (int i = 0; i < kCtSeeds; ++i) {
    const uint64_t seed = kCtFirstSeed + i;
    const std::string name = "seed " + std::to_string(seed);
    Simulation sim;
    s = Simulate(truth_setup, kCtDuration, seed, &sim);
    if (!s.ok() || sim.scales.count("wheel") != 1 ||
        sim.scales.at("wheel") != kTrueScale) {
      runs->failures.push_back(name + ": simulate: " + s.message());
      continue;
    }
    CalibrationLog log;
    log.path = "ct_speed_scale_" + std::to_string(seed) + ".csv";
    log.rows = sim.rows;
    CalibrationResult result;
    s = Calibrate(setup, {log}, MarginalScales(), &result);
    if (!s.ok() || !result.converged || result.parameters.size() != 1 ||
        result.parameters[0].sensor != "wheel" ||
        !result.parameters[0].is_scale) {
      runs->failures.push_back(
          name + ": calibrate: " + (s.ok() ? result.message : s.message()));
      continue;
    }
    const CalibratedParameter& p = result.parameters[0];
    const double std = std::sqrt(p.cov(0, 0));
    runs->estimates.push_back(p.value[0]);
    runs->stds.push_back(std);
    runs->z.push_back((p.value[0] - kTrueScale) / std);
  }
  runs->seconds = Seconds(start);
  const Moments mz = MomentsOf(runs->z), me = MomentsOf(runs->estimates);
  std::printf(
      "  ct wheel scale (true %.3f), %zu of %d seeds calibrated: mean "
      "estimate %.5f (std over seeds %.5f), reported std %.5f..%.5f; mean z "
      "%+.3f (bound %.3f), std z %.3f; %.1f s\n",
      kTrueScale, runs->z.size(), kCtSeeds, me.mean, me.std,
      runs->stds.empty()
          ? NAN
          : *std::min_element(runs->stds.begin(), runs->stds.end()),
      runs->stds.empty()
          ? NAN
          : *std::max_element(runs->stds.begin(), runs->stds.end()),
      mz.mean, 3.0 / std::sqrt(runs->z.size()), mz.std, runs->seconds);
  for (const std::string& f : runs->failures) {
    std::printf("  %s\n", f.c_str());
  }
  return *runs;
}

// Unbiased (mean z within 3/sqrt(N)) with an honest std (std of z in
// [0.6, 1.5]), every seed calibrated and converged. Measured (it fails):
// mean z +1.2, std z 0.9, mean estimate 0.0313 (+0.0013, ~6 standard errors
// of the mean). The bias follows q_speed (z +0.0 at q_speed 1e-4, +1.0 at
// 0.05, +1.6 at 0.5), not the turn rate's noise: the joint maximum's pull of
// the speed fluctuations' motion-prior cost (as in (a)), not the former bug.
TEST(CalibrationMonteCarlo, CtSpeedScaleWithoutTruthIsUnbiasedAndHonest) {
  const CtRuns& runs = CtSpeedScaleRuns();
  for (const std::string& f : runs.failures) ADD_FAILURE() << f;
  ExpectStandardNormal("wheel.scale", runs.z,
                       kCtSeeds - static_cast<int>(runs.failures.size()));
}

// The former bug's size: the ct motion factor's covariance, evaluated at the
// estimate, let a faster vehicle lower the cost and put the scale at 0.035
// to 0.119 for a true 0.03. The mean over the seeds must be within 0.002
// (about 10 standard errors of the mean, 2 of one seed's std) of the truth.
TEST(CalibrationMonteCarlo, CtSpeedScaleMeanIsNotInflated) {
  const CtRuns& runs = CtSpeedScaleRuns();
  ASSERT_GE(runs.estimates.size(), 20u);
  EXPECT_NEAR(MomentsOf(runs.estimates).mean, kTrueScale, 0.002);
}

}  // namespace
}  // namespace fgs
