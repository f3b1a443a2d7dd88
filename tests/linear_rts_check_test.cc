// The public known-answer check: tests/data/linear_rts (a copy of the public
// check), an independent Kalman/RTS answer for a linear cv + two-gnss log.

#include <cmath>

#include "gtest/gtest.h"
#include "problems/trajectory.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::RunProgram;

void ExpectTablesMatch(const StateTable& expected, const StateTable& actual,
                       double tol) {
  ASSERT_EQ(expected.t.size(), actual.t.size());
  for (size_t k = 0; k < expected.t.size(); ++k) {
    ASSERT_NEAR(expected.t[k], actual.t[k], 1e-9);
    for (int i = 0; i < expected.dim; ++i) {
      EXPECT_NEAR(expected.x[k][i], actual.x[k][i], tol)
          << "t=" << expected.t[k] << " x" << i + 1;
      for (int j = 0; j < expected.dim; ++j) {
        EXPECT_NEAR(expected.P[k](i, j), actual.P[k](i, j), tol)
            << "t=" << expected.t[k] << " P" << i + 1 << j + 1;
      }
    }
  }
}

TEST(LinearRtsCheck, FgsSmoothReproducesExpectedSmoothed) {
  const std::string dir = testing::TestDataDir() + "/linear_rts";
  const std::string out = testing::MakeTempDir() + "/est.csv";
  // Start from the EKF pass, not from a smoother's answer.
  const auto r = RunProgram(
      "fgs_smooth", "--setup=" + dir + "/setup.yaml --log=" + dir +
                        "/log.csv --out=" + out + " --initial_guess=filter");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  StateTable expected, actual;
  ASSERT_TRUE(
      ReadStateTable(dir + "/expected_smoothed.csv", 4, &expected).ok());
  ASSERT_TRUE(ReadStateTable(out, 4, &actual).ok());
  ExpectTablesMatch(expected, actual, 1e-8);
}

}  // namespace
}  // namespace fgs
