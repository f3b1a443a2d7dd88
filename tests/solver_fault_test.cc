// Solver faults: a solver that does not converge, a cost that is not finite,
// and a parameter the data do not determine. Through fgs_smooth (one line on
// stderr that names the log, a non-zero exit, no output file; with
// --allow_unconverged a written result and a warning) and at the library
// level (the solver core's Minimize and Linearize, SolveInStages on either
// solver, SmoothLog).

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "ceres/cost_function.h"
#include "gtest/gtest.h"
#include "problems/factor_graph.h"
#include "problems/log.h"
#include "problems/setup.h"
#include "problems/simulator.h"
#include "solver/batch_smoother.h"
#include "solver/core/block_qr.h"
#include "solver/core/linearizer.h"
#include "solver/core/trust_region.h"
#include "solver/initializer.h"
#include "solver/solve_stages.h"
#include "tests/test_util.h"

namespace fgs {
namespace {

using testing::FileExists;
using testing::ReadText;
using testing::RunProgram;
using testing::WriteText;

int Lines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

std::string Data(const std::string& scenario, const std::string& file) {
  return testing::SourceDir() + "/data/" + scenario + "/" + file;
}

std::string Flags(const std::string& setup, const std::string& log,
                  const std::string& out) {
  return "--setup=" + setup + " --log=" + log + " --out=" + out;
}

// The turn scenario (ct, gyro bias random walk) needs a few iterations.
TEST(FgsSmoothFaults, UnconvergedSolveFailsOnOneLineAndWritesNothing) {
  const std::string dir = testing::MakeTempDir();
  const std::string out = dir + "/estimates.csv";
  const testing::RunResult r = RunProgram(
      "fgs_smooth",
      Flags(Data("turn", "setup.yaml"), Data("turn", "log.csv"), out) +
          " --max_iterations=1 --quiet");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("did not converge in 1 iterations"), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("turn/log.csv"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--allow_unconverged"), std::string::npos) << r.err;
  EXPECT_FALSE(FileExists(out));
  // An earlier file of that name is left as it was.
  WriteText(out, "earlier\n");
  const testing::RunResult again = RunProgram(
      "fgs_smooth",
      Flags(Data("turn", "setup.yaml"), Data("turn", "log.csv"), out) +
          " --max_iterations=1 --quiet");
  EXPECT_NE(again.exit_code, 0);
  EXPECT_EQ(ReadText(out), "earlier\n");
}

TEST(FgsSmoothFaults, AllowUnconvergedWritesTheResultWithAWarning) {
  const std::string dir = testing::MakeTempDir();
  const std::string out = dir + "/estimates.csv";
  const testing::RunResult r = RunProgram(
      "fgs_smooth",
      Flags(Data("turn", "setup.yaml"), Data("turn", "log.csv"), out) +
          " --max_iterations=1 --allow_unconverged --quiet");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  // The first line is the warning that it did not converge; the fit report
  // (solver/core/fit_report.h) may add a warning for a group an unconverged
  // estimate does not fit. Warnings only, no error.
  ASSERT_GE(Lines(r.err), 1) << r.err;
  const std::string first = r.err.substr(0, r.err.find('\n'));
  EXPECT_EQ(first.rfind("fgs_smooth: warning: ", 0), 0u) << r.err;
  EXPECT_NE(first.find("did not converge"), std::string::npos) << r.err;
  size_t at = 0;
  for (int line = 0; line < Lines(r.err); ++line) {
    const size_t end = r.err.find('\n', at);
    const std::string text = r.err.substr(at, end - at);
    EXPECT_EQ(text.rfind("fgs_smooth: warning: ", 0), 0u) << text;
    if (line > 0) {
      EXPECT_NE(text.find("does not fit"), std::string::npos) << text;
    }
    at = end + 1;
  }
  EXPECT_EQ(r.err.find("error"), std::string::npos) << r.err;
  EXPECT_NE(r.out.find("NOT converged"), std::string::npos) << r.out;
  ASSERT_TRUE(FileExists(out));
  const std::string text = ReadText(out);
  EXPECT_GT(Lines(text), 3000);  // a header and 3001 states
  std::string lower = text;
  std::transform(lower.begin(), lower.end(), lower.begin(), ::tolower);
  EXPECT_EQ(lower.find("nan"), std::string::npos);
  EXPECT_EQ(lower.find("inf"), std::string::npos);
}

// A value of 1e308 is a finite number, but no sensor reports it: the log
// reader rejects it, naming the row by its line.
TEST(FgsSmoothFaults, ImpossibleValueNamesTheRowAndWritesNothing) {
  const std::string dir = testing::MakeTempDir();
  const std::string log = dir + "/log.csv";
  std::string text = ReadText(Data("gnss", "log.csv"));
  // Line 31 (t = 30): its first value becomes 1e308.
  size_t at = 0;
  for (int line = 1; line < 31; ++line) at = text.find('\n', at) + 1;
  const size_t value = text.find(',', text.find(',', at) + 1) + 1;
  text.replace(value, text.find(',', value) - value, "1e308");
  WriteText(log, text);
  for (const std::string extra : {"", " --allow_unconverged"}) {
    const std::string out = dir + "/estimates.csv";
    const testing::RunResult r = RunProgram(
        "fgs_smooth", Flags(Data("gnss", "setup.yaml"), log, out) + extra);
    EXPECT_NE(r.exit_code, 0) << extra;
    EXPECT_EQ(Lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(log + ":31: "), std::string::npos) << r.err;
    // Rejected as it is read (problems/log.cc, plausible values); a cost
    // that becomes infinite in the solve is SmoothLogFaults's below.
    EXPECT_NE(r.err.find("beyond 1e9"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("'gnss'"), std::string::npos) << r.err;
    EXPECT_FALSE(FileExists(out));
  }
}

// gnss is the only position sensor, and its bias has no prior: only the
// prior of the first state pins it (solver/determinacy.h).
constexpr char kUnpinnedBias[] = R"(state: cv
motion: {q: 0.5}
prior:
  t: 0.0
  mean: [0, 0, 5, 2]
  std: [2, 2, 1, 1]
sensors:
  gnss:
    type: gnss_position
    R: [[4.0, 0.5], [0.5, 3.0]]
    bias: {model: constant}
)";

TEST(FgsSmoothFaults, UndeterminedBiasIsNamedOnOneLine) {
  const std::string dir = testing::MakeTempDir();
  WriteText(dir + "/setup.yaml", kUnpinnedBias);
  const std::string out = dir + "/estimates.csv";
  const testing::RunResult r = RunProgram(
      "fgs_smooth", Flags(dir + "/setup.yaml", Data("gnss", "log.csv"), out) +
                        " --biases_out=" + dir + "/biases.csv");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("bias gnss is not determined by the data"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(FileExists(out));
  EXPECT_FALSE(FileExists(dir + "/biases.csv"));
}

fgs::Setup Parse(const std::string& yaml) {
  fgs::Setup setup;
  const Status s = ParseSetup(yaml, "setup.yaml", &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return setup;
}

std::vector<Measurement> Simulated(const fgs::Setup& setup, double duration) {
  Simulation sim;
  const Status s = Simulate(setup, duration, 11, &sim);
  EXPECT_TRUE(s.ok()) << s.message();
  for (size_t i = 0; i < sim.rows.size(); ++i) {
    sim.rows[i].line = static_cast<int>(i) + 2;
  }
  return sim.rows;
}

TEST(SmoothLogFaults,
     UndeterminedBiasIsNamedAndAPriorOrAnAbsoluteSensorFixesIt) {
  fgs::Setup setup = Parse(kUnpinnedBias);
  const std::vector<Measurement> rows = Simulated(setup, 60.0);
  SmootherResult result;
  Status s = SmoothLog(setup, rows, "log.csv", SmootherOptions(), &result);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("log.csv: bias gnss is not "
                             "determined by the data"),
            std::string::npos)
      << s.message();
  // With a prior of its own it is estimated.
  setup.sensors[0].bias.has_prior = true;
  setup.sensors[0].bias.prior_cov = 25.0 * Eigen::Matrix2d::Identity();
  s = SmoothLog(setup, rows, "log.csv", SmootherOptions(), &result);
  EXPECT_TRUE(s.ok()) << s.message();
  // And without one when a radar sees the absolute position (data/radar's
  // setup, its gnss bias prior removed).
  fgs::Setup radar;
  ASSERT_TRUE(LoadSetup(Data("radar", "setup.yaml"), &radar).ok());
  const int gnss = radar.FindSensor("gnss");
  radar.sensors[gnss].bias.has_prior = false;
  const std::vector<Measurement> radar_rows = Simulated(radar, 60.0);
  s = SmoothLog(radar, radar_rows, "log.csv", SmootherOptions(), &result);
  EXPECT_TRUE(s.ok()) << s.message();
}

// A beacon's bias and scale, neither with a prior, and a single row of it:
// one equation for two unknowns. The information is singular: the
// covariance step names the scale (eliminated after the bias).
TEST(SmoothLogFaults, SingularParameterIsNamed) {
  const fgs::Setup setup = Parse(R"(state: cv
motion: {q: 0.5}
prior: {t: 0, mean: [0, 0, 5, 2], std: [2, 2, 1, 1]}
sensors:
  gnss: {type: gnss_position, std: [1, 1]}
  beacon: {type: range, position: [30, -20], std: [0.3],
           bias: {model: constant}, scale: {model: constant}}
)");
  std::vector<Measurement> rows;
  for (const Measurement& m : Simulated(setup, 30.0)) {
    if (m.sensor == 0 || (m.sensor == 1 && m.t == 10.0)) rows.push_back(m);
  }
  ASSERT_EQ(rows.size(), 31u);
  SmootherResult result;
  const Status s =
      SmoothLog(setup, rows, "log.csv", SmootherOptions(), &result);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("scale beacon is not determined"),
            std::string::npos)
      << s.message();
  EXPECT_EQ(s.message().find('\n'), std::string::npos);
}

// A cost that is NaN everywhere, added to a graph's problem.
class NanCost : public ceres::CostFunction {
 public:
  explicit NanCost(int size) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->push_back(size);
  }
  bool Evaluate(double const* const*, double* r, double** j) const override {
    r[0] = std::numeric_limits<double>::quiet_NaN();
    if (j != nullptr && j[0] != nullptr) {
      for (int i = 0; i < parameter_block_sizes()[0]; ++i) j[0][i] = 1.0;
    }
    return true;
  }
};

// A cost that cannot be evaluated at all (returns false).
class FailingCost : public NanCost {
 public:
  using NanCost::NanCost;
  bool Evaluate(double const* const*, double*, double**) const override {
    return false;
  }
};

constexpr char kGnss[] = R"(state: cv
motion: {q: 0.5}
prior: {t: 0, mean: [0, 0, 5, 2], std: [2, 2, 1, 1]}
sensors:
  gnss: {type: gnss_position, std: [1, 1]}
)";

TEST(SolverFaults, NonFiniteOrFailingCostIsReportedNotSolved) {
  const fgs::Setup setup = Parse(kGnss);
  const std::vector<Measurement> rows = Simulated(setup, 20.0);
  for (bool nan : {true, false}) {
    const std::string what = nan ? "NaN" : "failing";
    FactorGraph graph;
    ASSERT_TRUE(BuildFactorGraph(setup, rows, "log.csv", &graph).ok());
    InitializeStates(InitialGuess::kSmoother, &graph);
    ceres::CostFunction* bad =
        nan ? new NanCost(graph.dim) : new FailingCost(graph.dim);
    // Tagged as a row of gnss (the 8th), so that a fault names it.
    ResidualBlock tag;
    tag.kind = ResidualKind::kMeasurement;
    tag.sensor = 0;
    tag.row = 7;
    const int bad_residual = graph.problem->AddResidualBlock(
        bad, nullptr, {graph.state_block[7]}, tag);
    const std::vector<int> blocks = graph.OrderedBlocks();
    const Ordering ordering(*graph.problem, blocks);
    const std::vector<double> start = SaveValues(*graph.problem, ordering);
    // The solver core refuses to start from it, naming the row.
    TrustRegionSummary summary;
    std::unique_ptr<BlockQr> factorization;
    const Status s = Minimize(graph.problem, ordering, TrustRegionOptions(),
                              &summary, &factorization);
    EXPECT_FALSE(s.ok()) << what;
    EXPECT_FALSE(summary.converged()) << what;
    EXPECT_EQ(factorization, nullptr) << what;
    EXPECT_NE(s.message().find("not finite"), std::string::npos) << s.message();
    EXPECT_NE(s.message().find("log.csv:" + std::to_string(rows[7].line) + ":"),
              std::string::npos)
        << s.message();
    // Nothing moved.
    EXPECT_EQ(SaveValues(*graph.problem, ordering), start) << what;
    // Both solvers of the staged solve refuse it, with allow-anything
    // options (no excuse to write it anyway).
    for (bool use_ceres : {false, true}) {
      StagedSolveOptions options;
      options.use_ceres = use_ceres;
      StagedSolveResult result;
      const Status staged =
          SolveInStages(graph.problem, {}, blocks, options, &result);
      EXPECT_FALSE(staged.ok()) << what << (use_ceres ? " ceres" : " core");
      EXPECT_FALSE(result.converged);
      EXPECT_NE(staged.message().find("not finite"), std::string::npos)
          << staged.message();
    }
    // The cost and the linearisation (the covariances' source) refuse it
    // too, naming the residual.
    double cost = 0.0;
    const EvaluationFault e = EvaluateCost(*graph.problem, &cost);
    EXPECT_TRUE(e.failed()) << what;
    EXPECT_EQ(e.residual, bad_residual) << what;
    BlockQr qr(ordering.sizes());
    const EvaluationFault l = Linearize(*graph.problem, ordering, &qr, &cost);
    EXPECT_TRUE(l.failed()) << what;
    EXPECT_EQ(l.residual, bad_residual) << what;
    EXPECT_NE(std::string(l.what).find("not finite"), std::string::npos)
        << l.what;
  }
}

TEST(SmoothLogFaults, InfiniteCostNamesTheRow) {
  const fgs::Setup setup = Parse(kGnss);
  std::vector<Measurement> rows = Simulated(setup, 20.0);
  rows[12].y[1] = -1e308;
  SmootherResult result;
  const Status s =
      SmoothLog(setup, rows, "log.csv", SmootherOptions(), &result);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind("log.csv:" + std::to_string(rows[12].line) +
                                  ": the cost is not finite (sensor 'gnss')",
                              0),
            0u)
      << s.message();
}

}  // namespace
}  // namespace fgs
