// The bias and scale files: read back what fgs_smooth and fgs_simulate
// write, and fgs_evaluate --biases/--truth_biases scores the estimates.

#include "problems/parameter_table.h"

#include <cmath>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::MakeTempDir;
using testing::ReadText;
using testing::RunProgram;
using testing::WriteText;

TEST(ReadParameterTable, ReadsBackWhatIsWrittenWithMixedDimensions) {
  std::vector<ParameterEstimate> rows(3);
  rows[0] = {0.0, "gnss", Eigen::Vector2d(1.5, -0.25), Eigen::Matrix2d()};
  rows[0].cov << 0.04, 0.01, 0.01, 0.09;
  rows[1] = {0.0, "wheel:scale", Eigen::VectorXd::Constant(1, 0.03),
             Eigen::MatrixXd::Constant(1, 1, 1e-4)};
  rows[2] = {0.5, "gyro", Eigen::VectorXd::Constant(1, -1.0 / 3),
             Eigen::MatrixXd::Constant(1, 1, 4e-4)};
  const std::string path = MakeTempDir() + "/b.csv";
  ASSERT_TRUE(WriteParameterEstimates(path, rows).ok());
  std::vector<ParameterEstimate> back;
  bool cov = false;
  const Status s = ReadParameterTable(path, &back, &cov);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_TRUE(cov);
  ASSERT_EQ(back.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(back[i].sensor, rows[i].sensor);
    EXPECT_EQ(back[i].t, rows[i].t);
    EXPECT_EQ(back[i].value, rows[i].value);  // bit-identical
    EXPECT_EQ(back[i].cov, rows[i].cov);
  }
  // Without covariances (fgs_simulate --truth_biases).
  for (ParameterEstimate& r : rows) r.cov.resize(0, 0);
  ASSERT_TRUE(WriteParameterEstimates(path, rows).ok());
  ASSERT_TRUE(ReadParameterTable(path, &back, &cov).ok());
  EXPECT_FALSE(cov);
  EXPECT_EQ(back[0].value, rows[0].value);
}

TEST(ReadParameterTable, FaultsNameTheFileAndLine) {
  const std::string dir = MakeTempDir();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"t,x1\n0,1\n", "b.csv:1: header must begin t,sensor,s1"},
      {"t,sensor,s1,P12\n0,a,1,2\n", "b.csv:1: after s1..s1 expected"},
      {"t,sensor,s1\n0,a\n", "b.csv:2: expected 3 fields, got 2"},
      {"t,sensor,s1,s2\n0,a,,1\n", "b.csv:2: no value in s1"},
      {"t,sensor,s1\n0,a,x\n", "b.csv:2: s1: 'x' is not a finite number"},
      {"t,sensor,s1\n", "b.csv: the file has no rows"},
  };
  for (const auto& [text, message] : cases) {
    WriteText(dir + "/b.csv", text);
    std::vector<ParameterEstimate> rows;
    bool cov;
    const Status s = ReadParameterTable(dir + "/b.csv", &rows, &cov);
    ASSERT_FALSE(s.ok()) << text;
    EXPECT_NE(s.message().find(message), std::string::npos)
        << s.message() << " (wanted " << message << ")";
  }
}

TEST(ScoreParameters, ConstantsGetErrorAndZWalksGetRmseAndNees) {
  std::vector<ParameterEstimate> est, truth;
  est.push_back({0.0, "gnss", Eigen::Vector2d(1.2, 0.0),
                 Eigen::Matrix2d::Identity() * 0.01});
  truth.push_back({0.0, "gnss", Eigen::Vector2d(1.0, 0.3), {}});
  for (int k = 1; k <= 4; ++k) {
    est.push_back({0.5 * k, "gyro", Eigen::VectorXd::Constant(1, 0.1 * k),
                   Eigen::MatrixXd::Constant(1, 1, 0.04)});
    truth.push_back(
        {0.5 * k, "gyro", Eigen::VectorXd::Constant(1, 0.1 * k + 0.2), {}});
  }
  truth.push_back({0.0, "radar", Eigen::Vector2d(0, 0), {}});
  std::vector<ParameterScore> scores;
  int truth_only = 0;
  ASSERT_TRUE(ScoreParameters(est, truth, 1e-9, &scores, &truth_only).ok());
  ASSERT_EQ(scores.size(), 2u);
  EXPECT_EQ(truth_only, 1);  // radar
  EXPECT_NEAR(scores[0].error[0], 0.2, 1e-12);
  EXPECT_NEAR(scores[0].z[0], 2.0, 1e-12);
  EXPECT_NEAR(scores[0].z[1], -3.0, 1e-12);
  EXPECT_EQ(scores[1].matched, 4);
  EXPECT_NEAR(scores[1].rmse[0], 0.2, 1e-12);
  EXPECT_NEAR(scores[1].nees, 1.0, 1e-12);  // (0.2 / 0.2)^2
  // Nothing in common: an error, not an empty report.
  truth.resize(1);
  truth[0].sensor = "other";
  EXPECT_FALSE(ScoreParameters(est, truth, 1e-9, &scores, &truth_only).ok());
}

constexpr const char* kSetup = R"(state: ct
motion: {q_speed: 0.1, q_turn_rate: 0.01}
prior:
  t: 0
  mean: [0, 0, 5, 0, 0]
  std: [1, 1, 1, 0.1, 0.01]
sensors:
  gyro:
    type: yaw_rate
    std: [0.005]
    rate: 2
    bias: {model: random_walk, q: 1e-6, prior_std: [0.05], true_value: [0.02]}
  wheel:
    type: speed
    std: [0.05]
    rate: 2
    scale: {model: constant, prior_std: [0.05], true_value: [0.03]}
  gnss:
    type: gnss_position
    std: [1, 1]
    bias: {model: constant, prior_std: [2, 2]}
)";

TEST(FgsEvaluate, ScoresTheBiasesOfASimulationAgainstItsTruth) {
  const std::string d = MakeTempDir();
  WriteText(d + "/s.yaml", kSetup);
  ASSERT_EQ(RunProgram("fgs_simulate", "--setup=" + d +
                                           "/s.yaml --duration=60 "
                                           "--seed=3 --log=" +
                                           d +
                                           "/log.csv "
                                           "--truth=" +
                                           d +
                                           "/truth.csv "
                                           "--truth_biases=" +
                                           d + "/tb.csv")
                .exit_code,
            0);
  ASSERT_EQ(
      RunProgram("fgs_smooth",
                 "--setup=" + d + "/s.yaml --log=" + d + "/log.csv --out=" + d +
                     "/e.csv --biases_out=" + d + "/b.csv --quiet")
          .exit_code,
      0);
  const std::string args = "--estimates=" + d + "/e.csv --truth=" + d +
                           "/truth.csv --biases=" + d +
                           "/b.csv --truth_biases=" + d + "/tb.csv";
  const testing::RunResult r = RunProgram("fgs_evaluate", args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("parameter gyro: 120 rows matched (0 without truth)"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("parameter wheel:scale: error "), std::string::npos);
  EXPECT_NE(r.out.find("parameter gnss: error "), std::string::npos);
  // The truth given as the estimates (no covariance) and one flag alone.
  const testing::RunResult swapped =
      RunProgram("fgs_evaluate", "--estimates=" + d + "/e.csv --truth=" + d +
                                     "/truth.csv --biases=" + d +
                                     "/tb.csv --truth_biases=" + d + "/b.csv");
  EXPECT_NE(swapped.exit_code, 0);
  EXPECT_NE(swapped.err.find("tb.csv:1: --biases has no covariance columns"),
            std::string::npos)
      << swapped.err;
  const testing::RunResult alone =
      RunProgram("fgs_evaluate", "--estimates=" + d + "/e.csv --truth=" + d +
                                     "/truth.csv --biases=" + d + "/b.csv");
  EXPECT_NE(alone.exit_code, 0);
  EXPECT_NE(alone.err.find("--biases and --truth_biases go together"),
            std::string::npos);
  EXPECT_TRUE(alone.out.empty()) << alone.out;
}

}  // namespace
}  // namespace fgs
