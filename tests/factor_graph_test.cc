// BuildFactorGraph's states and rows (problems/factor_graph.h) where rows
// share states a little apart (ct, per-sensor share tolerances): the
// measurements come sorted by state whatever order the rows' tolerances
// assign them in, the initial-guess filter then sees every row, and an
// integrated sensor's rows keep states of their own.

#include "problems/factor_graph.h"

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

}  // namespace
}  // namespace fgs
