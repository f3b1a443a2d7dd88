// A nonlinear least-squares problem: parameter blocks (in the caller's
// memory) and residual blocks, Ceres cost functions with optional robust
// losses, over them. The graph of a log is built into one
// (problems/factor_graph.h), the calibrator puts several graphs into one, and
// the solver core (solver/core/) linearises and solves it.
//
// Beside what a ceres::Problem holds, each residual records what it is (its
// kind, sensor and log row, for error messages and the fit report) and
// whether its noise depends on the state (StateDependentNoise), and each
// parameter block which of its components are angles and which are held
// fixed (a truth gives them), without a manifold.

#ifndef FGS_PROBLEMS_LEAST_SQUARES_H_
#define FGS_PROBLEMS_LEAST_SQUARES_H_

#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "ceres/cost_function.h"
#include "ceres/loss_function.h"
#include "factors/state_dependent_noise.h"
#include "problems/status.h"

namespace fgs {

enum class BlockKind : uint8_t { kState, kWalkBias, kBias, kScale };

// (Ordered so that it packs into 40 bytes: there is one per state.)
struct ParameterBlock {
  double* data = nullptr;
  int size = 0;
  uint32_t fixed = 0;   // components held (bit i: component i)
  uint32_t angles = 0;  // angle components, wrapped after every step
  // For labels: what the block is, and where.
  int sensor = -1;  // biases and scales
  int source = 0;   // the log (LeastSquares::source_names)
  BlockKind kind = BlockKind::kState;
  bool constant = false;  // held whole (a calibrated value, a full truth)
  double t = 0.0;         // states and random-walk biases

  bool IsFixed(int i) const { return (fixed >> i) & 1u; }
  bool IsAngle(int i) const { return (angles >> i) & 1u; }
  // The components a solver moves: all but the fixed ones; none if constant.
  int TangentSize() const;
};

enum class ResidualKind : uint8_t {
  kStatePrior,      // the setup's prior on a log's first state
  kMotion,          // the motion factor between consecutive states
  kMeasurement,     // a log row
  kParameterPrior,  // the prior of a bias or scale
  kRandomWalk,      // a random-walk bias between-factor
  kScaleLogDet,  // a scale's marginal-likelihood term (solver/scale_log_det.h)
};

// (Ordered so that it packs into 48 bytes: there are about two per state.)
struct ResidualBlock {
  std::unique_ptr<ceres::CostFunction> cost;
  const ceres::LossFunction* loss = nullptr;  // not owned; null: none
  StateDependentNoise* noise = nullptr;       // the cost, if it is one
  int sensor = -1;           // measurements, parameter priors, random walks
  int source = 0;            // the log
  int row = -1;              // measurements: the row's index in its log's rows
  uint32_t first_block = 0;  // into LeastSquares' block list
  uint16_t num_blocks = 0;
  ResidualKind kind = ResidualKind::kMeasurement;
  bool active = true;
};

class LeastSquares {
 public:
  LeastSquares() = default;
  LeastSquares(const LeastSquares&) = delete;
  LeastSquares& operator=(const LeastSquares&) = delete;

  // Returns the block's index. data must outlive the problem.
  int AddParameterBlock(double* data, int size, const ParameterBlock& tag);
  // Takes ownership of cost; blocks are parameter block indices in the
  // cost's order. Returns the residual's index.
  int AddResidualBlock(ceres::CostFunction* cost,
                       const ceres::LossFunction* loss,
                       const std::vector<int>& blocks,
                       const ResidualBlock& tag);
  // Takes ownership of a loss that residuals point to.
  const ceres::LossFunction* OwnLoss(ceres::LossFunction* loss);
  // Room for this many blocks and residuals, and residuals' block entries
  // (-1: two per residual).
  void Reserve(int parameter_blocks, int residual_blocks,
               int64_t block_entries = -1);
  int64_t num_block_entries() const {
    return static_cast<int64_t>(block_list_.size());
  }

  // A new, empty problem whose first `count` blocks stand for this one's
  // (the same values and descriptions): a part to build on its own against
  // them, and then Append.
  std::unique_ptr<LeastSquares> PartAgainst(int count) const;

  // Moves part's blocks from first_own on, and every residual, losses and
  // names (its sources' files and rows' lines) to the end of this problem,
  // and leaves part empty. part's blocks below first_own stand for this
  // problem's blocks of the same index (shared ones, which part was built
  // against). Part's block b >= first_own is then b + *block_offset here,
  // and its residual r is r + *residual_offset. So graphs built on their
  // own, on several threads, and appended in order make the problem that
  // building them into it one after another makes.
  void Append(LeastSquares* part, int first_own, int* block_offset,
              int* residual_offset);

  int num_parameter_blocks() const {
    return static_cast<int>(parameters_.size());
  }
  int num_residual_blocks() const {
    return static_cast<int>(residuals_.size());
  }
  const ParameterBlock& parameter(int i) const { return parameters_[i]; }
  ParameterBlock& parameter(int i) { return parameters_[i]; }
  const ResidualBlock& residual(int i) const { return residuals_[i]; }
  ResidualBlock& residual(int i) { return residuals_[i]; }
  // The parameter block indices of residual i.
  const int* blocks(int i) const {
    return &block_list_[residuals_[i].first_block];
  }
  int num_blocks(int i) const { return residuals_[i].num_blocks; }

  // The parameter values of residual i, one pointer per block.
  void Parameters(int i, double const** values) const;
  // Evaluates residual i's cost function at the blocks' values (jacobians as
  // Ceres takes them, row-major, may be null). False if it fails or gives
  // a value that is not finite.
  bool Evaluate(int i, double* residuals, double** jacobians) const;

  // Adds `correction` (the residual's size; empty: none) to residual i's
  // values wherever it is evaluated: the posterior-mean correction of a
  // scaled row under the scales' marginal likelihood (solver/
  // scale_log_det.h). ClearMeanCorrections removes every one.
  void SetMeanCorrection(int i, std::vector<double> correction);
  void ClearMeanCorrections() { mean_correction_.clear(); }

  // Sets every state-dependent noise at the current values. False (naming
  // the residual in *failed) if one cannot be set there.
  bool HoldNoiseAtCurrentPoint(int* failed = nullptr);

  // Names for labels and messages: the sensors (by index), the logs, and
  // each log's rows' lines in its file.
  std::vector<std::string> sensor_names;
  std::vector<std::string> source_names;
  std::vector<std::vector<int>> row_lines;
  // "state at t=12.5", "bias gnss at t=3", "bias gnss", "scale wheel",
  // prefixed by "LOG: " when there are several logs.
  std::string Label(int block) const;
  // An error about residual i that names its file and line: "log.csv:452:
  // WHAT (sensor 'beacon_1')", "log.csv: WHAT (the motion from t=1 to
  // t=1.5)", "log.csv: WHAT (the prior of the first state)".
  Status Fault(int residual, const std::string& what) const;

 private:
  std::vector<ParameterBlock> parameters_;
  std::vector<ResidualBlock> residuals_;
  // Per residual, a value added to its residuals (SetMeanCorrection).
  std::unordered_map<int, std::vector<double>> mean_correction_;
  std::vector<int> block_list_;
  std::vector<std::unique_ptr<ceres::LossFunction>> losses_;
};

}  // namespace fgs

#endif  // FGS_PROBLEMS_LEAST_SQUARES_H_
