// How fgs_calibrate and fgs_smooth --logs split a fleet over MPI ranks
// (solver/fleet_share.h): contiguous runs, each at least one log, cut where
// the running row count comes closest to an equal share. A wrong split
// would leave a rank without logs (a hang-free error, but no run) or put
// most rows on one rank.

#include "solver/fleet_share.h"

#include <cstdint>
#include <vector>

#include "gtest/gtest.h"

namespace fgs {
namespace {

TEST(SplitLogs, EqualLogsSplitEvenly) {
  EXPECT_EQ(SplitLogs({10, 10, 10, 10}, 2), (std::vector<int>{0, 2, 4}));
  EXPECT_EQ(SplitLogs({10, 10, 10, 10, 10, 10}, 3),
            (std::vector<int>{0, 2, 4, 6}));
  EXPECT_EQ(SplitLogs({10, 10, 10}, 1), (std::vector<int>{0, 3}));
}

TEST(SplitLogs, CutsByRowsNotByCount) {
  // 100 + 1 + 1 = 102 of 204 rows: the cut after the third log.
  EXPECT_EQ(SplitLogs({100, 1, 1, 1, 1, 100}, 2), (std::vector<int>{0, 3, 6}));
  // One log longer than a share: it gets a rank of its own.
  EXPECT_EQ(SplitLogs({1000, 1, 1}, 2), (std::vector<int>{0, 1, 3}));
  EXPECT_EQ(SplitLogs({1, 1, 1000}, 2), (std::vector<int>{0, 2, 3}));
}

TEST(SplitLogs, EveryRankGetsALogWhenRanksEqualLogs) {
  EXPECT_EQ(SplitLogs({1, 1, 1}, 3), (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(SplitLogs({1000, 1000, 1, 1}, 4),
            (std::vector<int>{0, 1, 2, 3, 4}));
  // Logs that could not be counted (0 rows) still count as one row.
  EXPECT_EQ(SplitLogs({0, 0, 0, 0}, 2), (std::vector<int>{0, 2, 4}));
}

TEST(ShareOfLogs, OneProcessHoldsEveryLog) {
  int begin = -1, end = -1;
  ShareOfLogs({"a.csv", "b.csv", "c.csv"}, nullptr, &begin, &end);
  EXPECT_EQ(begin, 0);
  EXPECT_EQ(end, 3);
}

}  // namespace
}  // namespace fgs
