// Gross errors in the rows: robust losses and chi-square gating.
//
// Each run simulates a scenario (fgs::Simulate) from data/radar (a
// range-bearing radar and a biased gnss) or data/beacons (three ranges), then
// corrupts 5 % of the rows, drawn at random, by +-20 standard deviations in
// every component (sign drawn per component; bearings wrapped). The same
// rows are smoothed
//   clean:    the uncorrupted rows, no loss, no gate (the reference);
//   plain:    corrupted, no loss, no gate;
//   huber:    corrupted, every sensor with a Huber loss, scale 1.5 (on the
//             whitened residual's norm: quadratic out to 1.5 sigma, the
//             usual ~95 % Gaussian efficiency);
//   cauchy:   corrupted, every sensor with a Cauchy loss, scale 2;
//   gated:    corrupted, no loss, every sensor gated at p = 0.999;
// and the position RMSE over all states of all seeds is compared with the
// clean run's: within 20 % for every robust variant, beyond it for plain.
// For the gated runs the gate's verdicts are also checked against the rows
// that were corrupted (most corrupted rows gated, few clean ones).

#include <cmath>
#include <cstdio>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "factors/angles.h"
#include "gtest/gtest.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/batch_smoother.h"
#include "tests/test_problems.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

constexpr int kSeeds = 10;
constexpr double kOutlierFraction = 0.05;
constexpr double kOutlierSigmas = 20.0;

enum class Variant { kClean, kPlain, kHuber, kCauchy, kGated };
const char* Name(Variant v) {
  switch (v) {
    case Variant::kClean:
      return "clean";
    case Variant::kPlain:
      return "plain";
    case Variant::kHuber:
      return "huber";
    case Variant::kCauchy:
      return "cauchy";
    case Variant::kGated:
      return "gated";
  }
  return "?";
}

Setup LoadScenario(const std::string& name) {
  Setup setup;
  const std::string path =
      testing::SourceDir() + "/data/" + name + "/setup.yaml";
  const Status s = LoadSetup(path, &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return setup;
}

Setup WithVariant(Setup setup, Variant v) {
  for (SensorSpec& s : setup.sensors) {
    if (v == Variant::kHuber) s.loss = {"huber", 1.5};
    if (v == Variant::kCauchy) s.loss = {"cauchy", 2.0};
    if (v == Variant::kGated) s.gate = 0.999;
  }
  return setup;
}

struct Totals {
  double position_se = 0.0;
  int states = 0;
  int gated = 0;
  int gated_corrupted = 0;  // gated rows that were corrupted
  int corrupted = 0;
  double rmse() const { return std::sqrt(position_se / states); }
};

// Runs every variant over kSeeds seeds of a scenario.
std::vector<Totals> RunScenario(const std::string& name, double duration) {
  const Setup base = LoadScenario(name);
  const std::vector<Variant> variants = {Variant::kClean, Variant::kPlain,
                                         Variant::kHuber, Variant::kCauchy,
                                         Variant::kGated};
  std::vector<Totals> totals(variants.size());
  for (int seed = 1; seed <= kSeeds; ++seed) {
    Simulation sim;
    const Status simulated = Simulate(base, duration, seed, &sim);
    EXPECT_TRUE(simulated.ok()) << simulated.message();
    std::vector<Measurement> corrupted_rows = sim.rows;
    const std::set<int> corrupted = testing::CorruptRows(
        base, seed, kOutlierFraction, kOutlierSigmas, &corrupted_rows);
    for (size_t v = 0; v < variants.size(); ++v) {
      const Setup setup = WithVariant(base, variants[v]);
      SmootherOptions options;  // as fgs_smooth runs: with covariances
      SmootherResult result;
      const Status s = SmoothLog(
          setup, variants[v] == Variant::kClean ? sim.rows : corrupted_rows,
          "<simulated>", options, &result);
      EXPECT_TRUE(s.ok()) << name << " seed " << seed << " "
                          << Name(variants[v]) << ": " << s.message();
      if (!s.ok()) continue;
      EXPECT_EQ(result.t.size(), sim.t.size());
      Totals& t = totals[v];
      for (size_t k = 0; k < sim.t.size() && k < result.t.size(); ++k) {
        t.position_se +=
            (result.x[k].head<2>() - sim.x[k].head<2>()).squaredNorm();
        ++t.states;
      }
      t.corrupted += static_cast<int>(corrupted.size());
      int64_t counted = 0;
      for (const GatedRow& g : result.gated.rows()) {
        ++t.gated;
        if (corrupted.count(g.row) > 0) ++t.gated_corrupted;
      }
      for (int64_t c : result.gated.per_sensor()) counted += c;
      EXPECT_EQ(counted, static_cast<int64_t>(result.gated.rows().size()));
      EXPECT_EQ(counted, result.gated.total());
    }
  }
  for (size_t v = 0; v < variants.size(); ++v) {
    std::printf("%-8s %-7s position RMSE %.4f (%.2fx clean)", name.c_str(),
                Name(variants[v]), totals[v].rmse(),
                totals[v].rmse() / totals[0].rmse());
    if (variants[v] == Variant::kGated) {
      std::printf(", gated %d rows, %d of the %d corrupted", totals[v].gated,
                  totals[v].gated_corrupted, totals[v].corrupted);
    }
    std::printf("\n");
  }
  return totals;
}

void CheckScenario(const std::string& name, double duration) {
  const std::vector<Totals> t = RunScenario(name, duration);
  const double clean = t[0].rmse();
  EXPECT_GT(t[1].rmse(), 1.2 * clean) << "plain: outliers did not hurt";
  EXPECT_LE(t[2].rmse(), 1.2 * clean) << "huber";
  EXPECT_LE(t[3].rmse(), 1.2 * clean) << "cauchy";
  EXPECT_LE(t[4].rmse(), 1.2 * clean) << "gated";
  // The gate finds most corrupted rows and few clean ones: at p = 0.999 a
  // clean row is gated with probability 1e-3 if the filter is consistent.
  const Totals& g = t[4];
  EXPECT_GE(g.gated_corrupted, 0.9 * g.corrupted);
  EXPECT_LE(g.gated - g.gated_corrupted, 0.01 * g.corrupted / kOutlierFraction);
}

TEST(Outliers, RobustLossesAndGatingKeepRadarRmseWithin20Percent) {
  CheckScenario("radar", 120.0);
}

TEST(Outliers, RobustLossesAndGatingKeepBeaconsRmseWithin20Percent) {
  CheckScenario("beacons", 120.0);
}

}  // namespace
}  // namespace fgs
