// BuildFactorGraph's states and rows (problems/factor_graph.h) where rows
// share states a little apart (ct, per-sensor share tolerances): the
// measurements come sorted by state whatever order the rows' tolerances
// assign them in, the initial-guess filter then sees every row, and an
// integrated sensor's rows keep states of their own.

#include "problems/factor_graph.h"

#include <memory>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "problems/setup.h"
#include "solver/initializer.h"

namespace fgs {
namespace {

Setup Parse(const std::string& yaml) {
  Setup setup;
  const Status s = ParseSetup(yaml, "setup.yaml", &setup);
  EXPECT_TRUE(s.ok()) << s.message();
  return setup;
}

Measurement Row(const Setup& setup, const std::string& sensor, double t,
                double y0, double y1 = 0.0) {
  Measurement m;
  m.t = t;
  m.sensor = setup.FindSensor(sensor);
  EXPECT_GE(m.sensor, 0) << sensor;
  m.dim = setup.sensors[m.sensor].type->dim;
  m.y[0] = y0;
  m.y[1] = y1;
  return m;
}

// Three gnss receivers of different noise, so of different share
// tolerances, and a radar (a bearing: no tolerance beyond the time
// resolution). Sharing is decided tolerance class by tolerance class, so a
// row may share a state later than the one a later row shares:
//   radar  t = 1.0    its own state 1.0;
//   fine   t = 1.17   within its tolerance of 1.0: shares 1.0;
//   mid    t = 1.32   beyond its tolerance of 1.0: a state 1.32;
//   coarse t = 1.165  nearer 1.32 than 1.0: shares 1.32,
// so in time order the rows' states are 1.32, 1.0, 1.32.
constexpr char kShared[] = R"(state: ct
motion: {q_speed: 0.05, q_turn_rate: 0.002}
prior: {t: 0, mean: [0, 0, 1, 0.5, 0.0], std: [2, 2, 0.5, 0.1, 0.02]}
sensors:
  radar: {type: range_bearing, position: [0, 0], std: [0.5, 0.01]}
  fine: {type: gnss_position, std: [0.1, 0.1]}
  mid: {type: gnss_position, std: [0.2, 0.2]}
  coarse: {type: gnss_position, std: [2, 2]}
)";

TEST(FactorGraph, MeasurementsAreSortedByStateWhateverTheTolerances) {
  const fgs::Setup setup = Parse(kShared);
  const double fine = ShareTolerance(setup, setup.sensors[1]);
  const double mid = ShareTolerance(setup, setup.sensors[2]);
  const double coarse = ShareTolerance(setup, setup.sensors[3]);
  // The premises of the case above.
  ASSERT_EQ(ShareTolerance(setup, setup.sensors[0]), setup.time_resolution);
  ASSERT_GE(fine, 0.17);
  ASSERT_LT(mid, 0.32);
  ASSERT_GT(mid, fine);
  ASSERT_GT(coarse, mid);
  ASSERT_GE(coarse, 0.165);
  const std::vector<Measurement> rows = {
      Row(setup, "radar", 1.0, 1.2, 0.6), Row(setup, "coarse", 1.165, 1.0, 0.6),
      Row(setup, "fine", 1.17, 1.0, 0.6), Row(setup, "mid", 1.32, 1.1, 0.7)};
  FactorGraph graph;
  const Status s = BuildFactorGraph(setup, rows, "log.csv", &graph);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(graph.times, std::vector<double>({0.0, 1.0, 1.32}));
  ASSERT_EQ(graph.measurements.size(), rows.size());
  std::vector<int> state_of(rows.size(), -1);
  for (size_t e = 0; e < graph.measurements.size(); ++e) {
    const MeasurementEntry& m = graph.measurements[e];
    if (e > 0) {
      EXPECT_LE(graph.measurements[e - 1].state, m.state) << "entry " << e;
    }
    state_of[m.row] = m.state;
  }
  EXPECT_EQ(state_of, std::vector<int>({1, 2, 1, 2}));
  // The filter walks them state by state: it sees every row.
  InitializerStats stats;
  InitializeStates(InitialGuess::kFilter, &graph, nullptr, &stats);
  EXPECT_EQ(stats.rows_used + stats.rows_held_back,
            static_cast<int64_t>(rows.size()));
}

// A gyro's heading change (integrated, over the interval since its previous
// row) at 5 Hz, with a turn-rate noise so small that a heading would share
// states 0.3 s apart: its rows keep states of their own (sharing the
// previous row's state would empty the interval), and the graph builds.
TEST(FactorGraph, IntegratedRowsKeepTheirOwnStates) {
  const fgs::Setup setup = Parse(R"(state: ct
motion: {q_speed: 0.05, q_turn_rate: 1.0e-6}
prior: {t: 0, mean: [0, 0, 8, 0.5, 0.05], std: [2, 2, 0.5, 0.1, 0.02]}
sensors:
  gyro: {type: heading_change, std: [0.001]}
)");
  EXPECT_EQ(ShareTolerance(setup, setup.sensors[0]), setup.time_resolution);
  std::vector<Measurement> rows;
  for (int k = 1; k <= 10; ++k)
    rows.push_back(Row(setup, "gyro", 0.2 * k, 0.01));
  FactorGraph graph;
  const Status s = BuildFactorGraph(setup, rows, "log.csv", &graph);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(graph.num_states(), 11);  // the prior's and one per row
  // The first row opens the first interval; each later one measures over
  // the interval from its previous row's state to its own.
  ASSERT_EQ(graph.measurements.size(), rows.size() - 1);
  for (const MeasurementEntry& m : graph.measurements) {
    EXPECT_EQ(m.prev_state + 1, m.state) << "row " << m.row;
    EXPECT_NEAR(m.dt, 0.2, 1e-12);
  }
}

// Two logs sharing a calibrated gnss offset and a held wheel scale: built
// one after another into one problem, and built each on its own against
// the shared blocks and then appended (FactorGraph::MoveInto, as the
// calibrator's threads do), the problems are the same: every block's values
// and tags, every residual's blocks, kind, source and row, the same
// residuals at the same values, the same names, and the graphs' indices
// renumbered to match.
constexpr char kTwoLogs[] = R"(state: cv
motion: {q: 0.2}
prior: {t: 0, mean: [0, 0, 1, 0.5], std: [5, 5, 1, 1]}
sensors:
  gnss:
    type: gnss_position
    std: [1, 1]
    bias: {model: constant, prior_std: [3, 3]}
  wheel: {type: speed, std: [0.1], scale: {model: constant, value: [0.01]}}
  beacon:
    type: range
    position: [3, 4]
    std: [0.5]
    bias: {model: random_walk, q: 0.01, prior_std: [1]}
)";

TEST(FactorGraph, GraphsBuiltApartAndMovedInAreTheGraphsBuiltInto) {
  const fgs::Setup setup = Parse(kTwoLogs);
  std::vector<std::vector<Measurement>> logs(2);
  for (int i = 0; i < 2; ++i) {
    for (int k = 1; k <= 6 + 2 * i; ++k) {
      const double t = 0.5 * k + 0.1 * i;
      logs[i].push_back(Row(setup, "gnss", t, 0.5 * t + i, 0.25 * t));
      logs[i].push_back(Row(setup, "wheel", t + 0.25, 1.1));
      logs[i].push_back(Row(setup, "beacon", t + 0.125, 5.0 - 0.1 * t));
    }
    for (size_t r = 0; r < logs[i].size(); ++r) {
      logs[i][r].line = static_cast<int>(r) + 2;
    }
  }
  auto shared_blocks = [&](SharedParameters* shared, LeastSquares* problem) {
    AddSharedBlock(setup, 0, false, 0, shared, problem);
    AddSharedBlock(setup, 1, true, 0, shared, problem);
  };
  // One after another.
  SharedParameters shared_a(setup);
  LeastSquares a;
  shared_blocks(&shared_a, &a);
  std::vector<std::unique_ptr<FactorGraph>> graphs_a;
  for (int i = 0; i < 2; ++i) {
    FactorGraphOptions o;
    o.problem = &a;
    o.shared = &shared_a;
    o.source = i;
    graphs_a.push_back(std::make_unique<FactorGraph>());
    ASSERT_TRUE(BuildFactorGraph(setup, logs[i], "log" + std::to_string(i), o,
                                 graphs_a.back().get())
                    .ok());
  }
  // Apart, then moved in.
  SharedParameters shared_b(setup);
  LeastSquares b;
  shared_blocks(&shared_b, &b);
  const int num_shared = b.num_parameter_blocks();
  std::vector<std::unique_ptr<FactorGraph>> graphs_b;
  for (int i = 0; i < 2; ++i) {
    std::unique_ptr<LeastSquares> part = b.PartAgainst(num_shared);
    FactorGraphOptions o;
    o.problem = part.get();
    o.shared = &shared_b;
    o.source = i;
    graphs_b.push_back(std::make_unique<FactorGraph>());
    ASSERT_TRUE(BuildFactorGraph(setup, logs[i], "log" + std::to_string(i), o,
                                 graphs_b.back().get())
                    .ok());
    graphs_b.back()->owned_problem = std::move(part);
  }
  for (auto& g : graphs_b) g->MoveInto(&b, num_shared);

  ASSERT_EQ(a.num_parameter_blocks(), b.num_parameter_blocks());
  ASSERT_EQ(a.num_residual_blocks(), b.num_residual_blocks());
  EXPECT_EQ(a.source_names, b.source_names);
  EXPECT_EQ(a.row_lines, b.row_lines);
  EXPECT_EQ(a.sensor_names, b.sensor_names);
  for (int k = 0; k < a.num_parameter_blocks(); ++k) {
    const ParameterBlock& pa = a.parameter(k);
    const ParameterBlock& pb = b.parameter(k);
    ASSERT_EQ(pa.size, pb.size) << k;
    EXPECT_EQ(pa.kind, pb.kind) << k;
    EXPECT_EQ(pa.source, pb.source) << k;
    EXPECT_EQ(pa.t, pb.t) << k;
    EXPECT_EQ(pa.constant, pb.constant) << k;
    for (int e = 0; e < pa.size; ++e) EXPECT_EQ(pa.data[e], pb.data[e]) << k;
  }
  for (int r = 0; r < a.num_residual_blocks(); ++r) {
    ASSERT_EQ(a.num_blocks(r), b.num_blocks(r)) << r;
    for (int k = 0; k < a.num_blocks(r); ++k) {
      EXPECT_EQ(a.blocks(r)[k], b.blocks(r)[k]) << r;
    }
    EXPECT_EQ(a.residual(r).kind, b.residual(r).kind) << r;
    EXPECT_EQ(a.residual(r).source, b.residual(r).source) << r;
    EXPECT_EQ(a.residual(r).row, b.residual(r).row) << r;
    const int m = a.residual(r).cost->num_residuals();
    ASSERT_EQ(m, b.residual(r).cost->num_residuals()) << r;
    std::vector<double> ra(m), rb(m);
    ASSERT_TRUE(a.Evaluate(r, ra.data(), nullptr));
    ASSERT_TRUE(b.Evaluate(r, rb.data(), nullptr));
    EXPECT_EQ(ra, rb) << r;
  }
  for (int i = 0; i < 2; ++i) {
    const FactorGraph& ga = *graphs_a[i];
    const FactorGraph& gb = *graphs_b[i];
    EXPECT_EQ(gb.problem, &b);
    EXPECT_EQ(ga.state_block, gb.state_block);
    EXPECT_EQ(ga.motion_residuals, gb.motion_residuals);
    EXPECT_EQ(ga.prior, gb.prior);
    ASSERT_EQ(ga.measurements.size(), gb.measurements.size());
    for (size_t k = 0; k < ga.measurements.size(); ++k) {
      EXPECT_EQ(ga.measurements[k].residual, gb.measurements[k].residual);
    }
    for (size_t s = 0; s < ga.sensors.size(); ++s) {
      EXPECT_EQ(ga.sensors[s].bias_block, gb.sensors[s].bias_block) << s;
      EXPECT_EQ(ga.sensors[s].scale_block, gb.sensors[s].scale_block) << s;
    }
  }
}

}  // namespace
}  // namespace fgs
