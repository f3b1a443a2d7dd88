// The calibrator's joint problem (calibrator.h): every log's graph built
// into one LeastSquares problem, the calibration parameters shared, and
// each log's start.

#ifndef FGS_SOLVER_CALIBRATION_PROBLEM_H_
#define FGS_SOLVER_CALIBRATION_PROBLEM_H_

#include <memory>
#include <set>
#include <string>
#include <vector>

#include "problems/factor_graph.h"
#include "problems/least_squares.h"
#include "problems/truth_constraints.h"
#include "solver/calibrator.h"
#include "solver/core/gate.h"

namespace fgs {

// A constant bias or scale shared by the logs: a calibration target (model
// constant, no value) or an earlier calibration entering as a prior (value
// and cov), which is estimated with the rest but not written.
struct SharedBlock {
  int sensor = 0;
  bool is_scale = false;
  int dim = 0;
  bool target = false;
  std::string name;  // "sensor 'gnss' bias"
};

std::vector<SharedBlock> FindSharedBlocks(const Setup& setup);

class JointProblem {
 public:
  explicit JointProblem(const Setup& setup);

  // Builds every log's graph and starts it: each log on its own (its
  // filter, with the calibration at its prior's mean, then its truth where
  // it has one), or, with warm (the previous round's, for the same logs),
  // at warm's states and calibration. The rows a log's filter gates are
  // left out, once and for all: warm's verdicts are kept. The shared blocks
  // in `held` are held at their prior's mean. The logs are started on up to
  // num_threads threads (the start does not depend on the count).
  //
  // The shared blocks any log of the fleet (every rank's) has rows of come
  // first, in shared_blocks' order, with their priors: the same on every
  // rank. Each log's blocks and residuals carry its index in the fleet
  // (share.first_log + i) as their source.
  Status Build(const Setup& setup, const std::vector<CalibrationLog>& logs,
               const std::vector<SharedBlock>& shared_blocks,
               const std::set<int>& held, const JointProblem* warm,
               const FleetShare& share, int num_threads, Progress* progress);

  // The graph of the fleet's log `source`, or null if it is on another rank.
  const FactorGraph* GraphOf(int source) const {
    const int i = source - first_log_;
    return i >= 0 && i < static_cast<int>(graphs_.size()) ? graphs_[i].get()
                                                          : nullptr;
  }

  // The problem block of a shared block, or -1 if no log has rows of it.
  int Block(const SharedBlock& b) const;
  double* Data(const SharedBlock& b);
  // Every log's state and random-walk blocks, log by log in time order.
  std::vector<int> StateBlocks() const;

  LeastSquares& problem() { return problem_; }
  const LeastSquares& problem() const { return problem_; }
  const std::vector<std::unique_ptr<FactorGraph>>& graphs() const {
    return graphs_;
  }
  const GatedRows& gated() const { return gated_; }

 private:
  // Declared first: destroyed after the graphs that point into it.
  LeastSquares problem_;
  SharedParameters shared_;
  std::vector<std::unique_ptr<FactorGraph>> graphs_;
  int first_log_ = 0;
  std::vector<StateConstraints> constraints_;
  // Per log: the measurements its filter gated (indices into its graph's
  // measurements as built).
  std::vector<std::vector<int>> gated_measurements_;
  GatedRows gated_;
};

}  // namespace fgs

#endif  // FGS_SOLVER_CALIBRATION_PROBLEM_H_
