// 10^5 steps of the sliding window run in constant memory: the resident set
// size after a warm-up does not grow with the number of steps.

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>

#include "gtest/gtest.h"
#include "problems/setup.h"
#include "solver/sliding_window.h"

namespace fgs {
namespace {

// VmRSS from /proc/self/status, in kB.
long ResidentKb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

TEST(WindowMemory, HundredThousandStepsInConstantMemory) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "AddressSanitizer holds freed memory in quarantine, so the "
                  "RSS does not measure the window (LeakSanitizer checks this "
                  "build for leaks instead)";
#endif
  fgs::Setup setup;
  const Status s = ParseSetup(
      "state: cv\n"
      "motion: {q: 0.2}\n"
      "prior: {t: 0, mean: [40, -30, -2, 3], std: [5, 5, 2, 2]}\n"
      "sensors:\n"
      "  radar: {type: range_bearing, position: [0, 0], std: [0.5, 0.01]}\n"
      "  gnss: {type: gnss_position, std: [1.5, 1.5], bias: {model: "
      "constant, prior_std: [5, 5]}}\n",
      "memory.yaml", &setup);
  ASSERT_TRUE(s.ok()) << s.message();
  WindowOptions options;
  options.states = 10;
  SlidingWindow window(setup, options);

  // A target on a slow circle around the radar; the rows are made on the
  // fly, so that nothing but the window grows with the run.
  std::mt19937_64 rng(1);
  std::normal_distribution<double> noise;
  auto step = [&](int k) {
    const double t = 0.5 * (k + 1);
    const double a = 0.01 * t;
    const double px = 50.0 * std::cos(a), py = 50.0 * std::sin(a);
    Measurement m;
    m.t = t;
    m.sensor = 0;
    m.dim = 2;
    m.y[0] = std::hypot(px, py) + 0.5 * noise(rng);
    m.y[1] = std::atan2(py, px) + 0.01 * noise(rng);
    m.line = k;
    ASSERT_TRUE(window.Process().ok());
    ASSERT_TRUE(window.Push(m).ok());
    if (k % 2 == 0) {
      m.sensor = 1;
      m.y[0] = px + 1.5 * noise(rng);
      m.y[1] = py + 1.5 * noise(rng);
      ASSERT_TRUE(window.Push(m).ok());
    }
    ASSERT_LE(window.num_states(), 11);
  };
  constexpr int kWarmUp = 10000;
  constexpr int kSteps = 100000;
  for (int k = 0; k < kWarmUp; ++k) step(k);
  const long before = ResidentKb();
  ASSERT_GT(before, 0);
  for (int k = kWarmUp; k < kWarmUp + kSteps; ++k) step(k);
  ASSERT_TRUE(window.Process().ok());
  const long after = ResidentKb();
  EXPECT_EQ(window.counters().steps, kWarmUp + kSteps + 1);
  EXPECT_EQ(window.counters().rows_dropped, 0);
  EXPECT_LT(after - before, 512) << "RSS grew from " << before << " kB to "
                                 << after << " kB over " << kSteps << " steps";
  // The estimate is still sound after the long run.
  const WindowEstimate& e = window.newest();
  const double t = e.t, a = 0.01 * t;
  EXPECT_NEAR(e.x[0], 50.0 * std::cos(a), 5.0);
  EXPECT_NEAR(e.x[1], 50.0 * std::sin(a), 5.0);
  std::printf("RSS %ld kB before, %ld kB after %d steps\n", before, after,
              kSteps);
}

}  // namespace
}  // namespace fgs
