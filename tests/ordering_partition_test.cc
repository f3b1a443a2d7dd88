// The partition an Ordering finds (solver/core/linearizer.h): one segment
// per log's run of blocks, the constant biases and scales at the end as the
// tail, segments joined where a residual spans two logs, and each residual
// of a log in its log's segment. A wrong partition would put rows
// of two logs in one segment's storage, or a log's rows in another's.

#include <vector>

#include "ceres/cost_function.h"
#include "gtest/gtest.h"
#include "problems/least_squares.h"
#include "solver/core/linearizer.h"

namespace fgs {
namespace {

// A residual of one row over blocks of size 1; never evaluated here.
class Row : public ceres::CostFunction {
 public:
  explicit Row(int num_blocks) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->assign(num_blocks, 1);
  }
  bool Evaluate(double const* const*, double* residuals,
                double**) const override {
    residuals[0] = 0.0;
    return true;
  }
};

struct Problem {
  LeastSquares ls;
  std::vector<double> values = std::vector<double>(64, 0.0);
  int Block(BlockKind kind, int source) {
    ParameterBlock tag;
    tag.kind = kind;
    tag.source = source;
    const int i = ls.num_parameter_blocks();
    return ls.AddParameterBlock(&values[i], 1, tag);
  }
  int Residual(const std::vector<int>& blocks, int source = 0) {
    ResidualBlock tag;
    tag.source = source;
    return ls.AddResidualBlock(new Row(static_cast<int>(blocks.size())),
                               nullptr, blocks, tag);
  }
};

TEST(OrderingPartition, OneSegmentPerLogAndTheSharedBlocksAsTail) {
  Problem p;
  // Three logs of 2, 3 and 2 states, then a shared bias and scale.
  std::vector<int> order;
  for (int log = 0; log < 3; ++log) {
    for (int k = 0; k < (log == 1 ? 3 : 2); ++k) {
      order.push_back(p.Block(BlockKind::kState, log));
    }
  }
  const int bias = p.Block(BlockKind::kBias, 0);
  const int scale = p.Block(BlockKind::kScale, 0);
  order.push_back(bias);
  order.push_back(scale);
  const int motion = p.Residual({order[0], order[1]});
  const int row = p.Residual({order[3], bias, scale});
  const int prior = p.Residual({scale});
  const int last_log = p.Residual({order[6], bias});
  const Ordering ordering(p.ls, order, 2);
  const BlockPartition& partition = ordering.partition();
  EXPECT_EQ(partition.segment_begin, (std::vector<int>{0, 2, 5}));
  EXPECT_EQ(partition.tail_begin, 7);
  EXPECT_EQ(partition.num_threads, 2);
  ASSERT_EQ(ordering.num_parts(), 4);
  EXPECT_EQ(ordering.part_residuals(0), std::vector<int>{motion});
  EXPECT_EQ(ordering.part_residuals(1), std::vector<int>{row});
  EXPECT_EQ(ordering.part_residuals(2), std::vector<int>{last_log});
  EXPECT_EQ(ordering.part_residuals(3), std::vector<int>{prior});
}

TEST(OrderingPartition, AResidualAcrossTwoLogsJoinsTheirSegments) {
  Problem p;
  std::vector<int> order;
  for (int log = 0; log < 4; ++log) {
    order.push_back(p.Block(BlockKind::kState, log));
    order.push_back(p.Block(BlockKind::kState, log));
  }
  order.push_back(p.Block(BlockKind::kBias, 0));
  p.Residual({order[7], order[3]});  // logs 3 and 1: 1, 2 and 3 join
  const Ordering ordering(p.ls, order);
  EXPECT_EQ(ordering.partition().segment_begin, (std::vector<int>{0, 2}));
  EXPECT_EQ(ordering.partition().tail_begin, 8);
  EXPECT_EQ(ordering.part_residuals(1), std::vector<int>{0});
}

TEST(OrderingPartition, OneLogWithoutConstantsIsOneSegmentWithoutTail) {
  Problem p;
  std::vector<int> order;
  for (int k = 0; k < 3; ++k) order.push_back(p.Block(BlockKind::kState, 0));
  order.push_back(p.Block(BlockKind::kWalkBias, 0));
  p.Residual({order[0], order[3]});
  const Ordering ordering(p.ls, order);
  EXPECT_EQ(ordering.partition().segment_begin, std::vector<int>{0});
  EXPECT_EQ(ordering.partition().tail_begin, 4);
  EXPECT_EQ(ordering.num_parts(), 2);
  EXPECT_TRUE(ordering.part_residuals(1).empty());
  // Only constants: an empty segment, and the tail of them all (the shape
  // every MPI rank has, whatever its logs hold).
  Problem q;
  const std::vector<int> constants = {q.Block(BlockKind::kBias, 0),
                                      q.Block(BlockKind::kScale, 0)};
  const Ordering only(q.ls, constants);
  EXPECT_EQ(only.partition().segment_begin, std::vector<int>{0});
  EXPECT_EQ(only.partition().tail_begin, 0);
  EXPECT_EQ(only.num_parts(), 2);
}

// A log's rows stay with the log, also where its states are held (a full
// truth): on its held state and the shared bias, a row's first ordered
// block is the tail's, but on an MPI rank the row must be eliminated and
// summed with its log, once, and the tail's rows must be every rank's
// alike. A log with no ordered block gets an empty segment, in log order.
TEST(OrderingPartition, ALogsRowsOnHeldStatesStayWithTheLog) {
  Problem p;
  std::vector<int> order;
  order.push_back(p.Block(BlockKind::kState, 0));
  order.push_back(p.Block(BlockKind::kState, 0));
  const int held0 = p.Block(BlockKind::kState, 0);
  const int held1 = p.Block(BlockKind::kState, 1);  // log 1: all held
  order.push_back(p.Block(BlockKind::kState, 2));
  const int held2 = p.Block(BlockKind::kState, 2);
  const int bias = p.Block(BlockKind::kBias, 0);
  order.push_back(bias);
  const int log1_row = p.Residual({held1, bias}, 1);
  const int log1_constant = p.Residual({held1}, 1);
  const int log2_row = p.Residual({held2, bias}, 2);
  const int log0_constant = p.Residual({held0}, 0);
  const int prior = p.Residual({bias}, 0);
  const Ordering ordering(p.ls, order);
  EXPECT_EQ(ordering.partition().segment_begin, (std::vector<int>{0, 2, 2}));
  EXPECT_EQ(ordering.partition().tail_begin, 3);
  ASSERT_EQ(ordering.num_parts(), 4);
  EXPECT_EQ(ordering.part_residuals(0), std::vector<int>{log0_constant});
  EXPECT_EQ(ordering.part_residuals(1),
            (std::vector<int>{log1_row, log1_constant}));
  EXPECT_EQ(ordering.part_residuals(2), std::vector<int>{log2_row});
  EXPECT_EQ(ordering.part_residuals(3), std::vector<int>{prior});
}

}  // namespace
}  // namespace fgs
