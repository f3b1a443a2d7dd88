#include "problems/least_squares.h"

#include <algorithm>
#include <cmath>

#include "glog/logging.h"
#include "problems/output_file.h"

namespace fgs {

int ParameterBlock::TangentSize() const {
  if (constant) return 0;
  int n = 0;
  for (int i = 0; i < size; ++i) n += IsFixed(i) ? 0 : 1;
  return n;
}

int LeastSquares::AddParameterBlock(double* data, int size,
                                    const ParameterBlock& tag) {
  CHECK(data != nullptr);
  CHECK(size > 0 && size <= 32);
  ParameterBlock b = tag;
  b.data = data;
  b.size = size;
  parameters_.push_back(b);
  return static_cast<int>(parameters_.size()) - 1;
}

int LeastSquares::AddResidualBlock(ceres::CostFunction* cost,
                                   const ceres::LossFunction* loss,
                                   const std::vector<int>& blocks,
                                   const ResidualBlock& tag) {
  CHECK(cost != nullptr);
  CHECK_EQ(cost->parameter_block_sizes().size(), blocks.size());
  ResidualBlock r;
  r.cost.reset(cost);
  r.loss = loss;
  r.noise = dynamic_cast<StateDependentNoise*>(cost);
  r.kind = tag.kind;
  r.sensor = tag.sensor;
  r.source = tag.source;
  r.row = tag.row;
  r.active = tag.active;
  r.first_block = static_cast<uint32_t>(block_list_.size());
  r.num_blocks = static_cast<uint16_t>(blocks.size());
  for (size_t k = 0; k < blocks.size(); ++k) {
    CHECK(blocks[k] >= 0 && blocks[k] < num_parameter_blocks());
    CHECK_EQ(cost->parameter_block_sizes()[k], parameters_[blocks[k]].size);
  }
  block_list_.insert(block_list_.end(), blocks.begin(), blocks.end());
  residuals_.push_back(std::move(r));
  return static_cast<int>(residuals_.size()) - 1;
}

const ceres::LossFunction* LeastSquares::OwnLoss(ceres::LossFunction* loss) {
  if (loss == nullptr) return nullptr;
  losses_.emplace_back(loss);
  return loss;
}

namespace {

// At least n, and at least twice the capacity when it must grow: graph after
// graph reserving its own room (the calibrator's logs) then costs amortised
// linear time, not a copy of everything per graph.
template <typename T>
void Grow(std::vector<T>* v, size_t n) {
  if (n > v->capacity()) v->reserve(std::max(n, 2 * v->capacity()));
}

}  // namespace

void LeastSquares::Reserve(int parameter_blocks, int residual_blocks,
                           int64_t block_entries) {
  Grow(&parameters_, parameter_blocks);
  Grow(&residuals_, residual_blocks);
  Grow(&block_list_, block_entries >= 0
                         ? static_cast<size_t>(block_entries)
                         : static_cast<size_t>(residual_blocks) * 2);
}

std::unique_ptr<LeastSquares> LeastSquares::PartAgainst(int count) const {
  CHECK_LE(count, num_parameter_blocks());
  auto part = std::make_unique<LeastSquares>();
  for (int b = 0; b < count; ++b) {
    part->AddParameterBlock(parameters_[b].data, parameters_[b].size,
                            parameters_[b]);
  }
  return part;
}

void LeastSquares::Append(LeastSquares* part, int first_own, int* block_offset,
                          int* residual_offset) {
  CHECK(part != this);
  CHECK_LE(first_own, num_parameter_blocks());
  CHECK_LE(first_own, part->num_parameter_blocks());
  CHECK(part->mean_correction_.empty());
  const int block_shift = num_parameter_blocks() - first_own;
  *block_offset = block_shift;
  *residual_offset = num_residual_blocks();
  Reserve(num_parameter_blocks() + part->num_parameter_blocks() - first_own,
          num_residual_blocks() + part->num_residual_blocks(),
          num_block_entries() + part->num_block_entries());
  parameters_.insert(parameters_.end(), part->parameters_.begin() + first_own,
                     part->parameters_.end());
  for (ResidualBlock& r : part->residuals_) {
    const int* blocks = &part->block_list_[r.first_block];
    const int n = r.num_blocks;
    r.first_block = static_cast<uint32_t>(block_list_.size());
    for (int k = 0; k < n; ++k) {
      block_list_.push_back(blocks[k] < first_own ? blocks[k]
                                                  : blocks[k] + block_shift);
    }
    residuals_.push_back(std::move(r));
  }
  for (auto& loss : part->losses_) losses_.push_back(std::move(loss));
  if (sensor_names.empty()) sensor_names = std::move(part->sensor_names);
  for (size_t s = 0; s < part->source_names.size(); ++s) {
    if (part->source_names[s].empty()) continue;
    if (source_names.size() <= s) source_names.resize(s + 1);
    source_names[s] = std::move(part->source_names[s]);
    if (s < part->row_lines.size()) {
      if (row_lines.size() <= s) row_lines.resize(s + 1);
      row_lines[s] = std::move(part->row_lines[s]);
    }
  }
  part->parameters_.clear();
  part->residuals_.clear();
  part->block_list_.clear();
  part->losses_.clear();
  part->sensor_names.clear();
  part->source_names.clear();
  part->row_lines.clear();
}

void LeastSquares::Parameters(int i, double const** values) const {
  const int* b = blocks(i);
  for (int k = 0; k < num_blocks(i); ++k) values[k] = parameters_[b[k]].data;
}

bool LeastSquares::Evaluate(int i, double* residuals,
                            double** jacobians) const {
  const double* values[16];
  CHECK_LE(num_blocks(i), 16);
  Parameters(i, values);
  const ceres::CostFunction& cost = *residuals_[i].cost;
  if (!cost.Evaluate(values, residuals, jacobians)) return false;
  const int m = cost.num_residuals();
  if (!mean_correction_.empty()) {
    const auto c = mean_correction_.find(i);
    if (c != mean_correction_.end()) {
      for (int k = 0; k < m; ++k) residuals[k] += c->second[k];
    }
  }
  for (int k = 0; k < m; ++k) {
    if (!std::isfinite(residuals[k])) return false;
  }
  if (jacobians == nullptr) return true;
  for (int k = 0; k < num_blocks(i); ++k) {
    if (jacobians[k] == nullptr) continue;
    const int n = m * parameters_[blocks(i)[k]].size;
    for (int e = 0; e < n; ++e) {
      if (!std::isfinite(jacobians[k][e])) return false;
    }
  }
  return true;
}

void LeastSquares::SetMeanCorrection(int i, std::vector<double> correction) {
  if (correction.empty()) {
    mean_correction_.erase(i);
  } else {
    CHECK_EQ(static_cast<int>(correction.size()),
             residuals_[i].cost->num_residuals());
    mean_correction_[i] = std::move(correction);
  }
}

bool LeastSquares::HoldNoiseAtCurrentPoint(int* failed) {
  const double* values[16];
  for (int i = 0; i < num_residual_blocks(); ++i) {
    ResidualBlock& r = residuals_[i];
    if (r.noise == nullptr) continue;
    Parameters(i, values);
    if (!r.noise->SetNoiseReference(values)) {
      if (failed != nullptr) *failed = i;
      return false;
    }
  }
  return true;
}

std::string LeastSquares::Label(int block) const {
  const ParameterBlock& b = parameters_[block];
  auto sensor = [&]() {
    return b.sensor >= 0 && b.sensor < static_cast<int>(sensor_names.size())
               ? sensor_names[b.sensor]
               : "sensor " + std::to_string(b.sensor);
  };
  std::string label;
  switch (b.kind) {
    case BlockKind::kState:
      label = "state at t=" + FormatDouble(b.t);
      break;
    case BlockKind::kWalkBias:
      label = "bias " + sensor() + " at t=" + FormatDouble(b.t);
      break;
    case BlockKind::kBias:
      label = "bias " + sensor();
      break;
    case BlockKind::kScale:
      label = "scale " + sensor();
      break;
  }
  if (source_names.size() > 1 && b.kind != BlockKind::kBias &&
      b.kind != BlockKind::kScale &&
      b.source < static_cast<int>(source_names.size())) {
    label = source_names[b.source] + ": " + label;
  }
  return label;
}

Status LeastSquares::Fault(int residual, const std::string& what) const {
  const ResidualBlock& r = residuals_[residual];
  const std::string file = r.source < static_cast<int>(source_names.size())
                               ? source_names[r.source]
                               : std::string("log");
  auto sensor = [&]() {
    return r.sensor >= 0 && r.sensor < static_cast<int>(sensor_names.size())
               ? "sensor '" + sensor_names[r.sensor] + "'"
               : std::string("a sensor");
  };
  switch (r.kind) {
    case ResidualKind::kMeasurement: {
      int line = 0;
      if (r.source < static_cast<int>(row_lines.size()) && r.row >= 0 &&
          r.row < static_cast<int>(row_lines[r.source].size())) {
        line = row_lines[r.source][r.row];
      }
      return Status::AtLine(file, line, what + " (" + sensor() + ")");
    }
    case ResidualKind::kMotion: {
      const int* b = blocks(residual);
      return Status::AtLine(
          file, 0,
          what + " (the motion from t=" + FormatDouble(parameters_[b[0]].t) +
              " to t=" + FormatDouble(parameters_[b[1]].t) + ")");
    }
    case ResidualKind::kStatePrior:
      return Status::AtLine(file, 0, what + " (the prior of the first state)");
    case ResidualKind::kParameterPrior:
      return Status::AtLine(
          file, 0, what + " (the prior of a parameter of " + sensor() + ")");
    case ResidualKind::kRandomWalk:
      return Status::AtLine(
          file, 0, what + " (the bias random walk of " + sensor() + ")");
    case ResidualKind::kScaleLogDet:
      return Status::AtLine(file, 0,
                            what +
                                " (the marginal-likelihood term of the "
                                "scale of " +
                                sensor() + ")");
  }
  return Status::AtLine(file, 0, what);
}

}  // namespace fgs
