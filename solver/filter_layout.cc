#include "solver/filter_layout.h"

#include <cmath>
#include <unordered_map>

#include "Eigen/Cholesky"
#include "factors/linear_factor.h"
#include "factors/random_walk_cost.h"
#include "glog/logging.h"

namespace fgs {
namespace {

// The covariance (L^T L)^-1 of a one-block Gaussian prior (a LinearFactor).
Eigen::MatrixXd PriorCovariance(const ceres::CostFunction& cost) {
  const auto* prior = dynamic_cast<const LinearFactor*>(&cost);
  CHECK(prior != nullptr && prior->blocks().size() == 1);
  const Eigen::MatrixXd& l = prior->blocks()[0].jacobian;
  const Eigen::MatrixXd info = l.transpose() * l;
  return info.ldlt().solve(Eigen::MatrixXd::Identity(info.rows(), info.cols()));
}

}  // namespace

FilterLayout::FilterLayout(FactorGraph* graph) : graph_(graph) {
  const LeastSquares& problem = *graph->problem;
  n_ = graph->dim;
  // The priors of parameter blocks, and the random-walk covariance over
  // the step from each walk block, by block.
  std::unordered_map<int, Eigen::MatrixXd> prior_of, walk_from;
  for (int i = 0; i < problem.num_residual_blocks(); ++i) {
    const ResidualBlock& r = problem.residual(i);
    if (r.kind == ResidualKind::kParameterPrior) {
      prior_of[problem.blocks(i)[0]] = PriorCovariance(*r.cost);
    } else if (r.kind == ResidualKind::kRandomWalk) {
      const auto* walk = dynamic_cast<const RandomWalkCost*>(r.cost.get());
      CHECK(walk != nullptr);
      const Eigen::MatrixXd l = walk->sqrt_information();
      const Eigen::MatrixXd info = l.transpose() * l;
      walk_from[problem.blocks(i)[0]] = info.ldlt().solve(
          Eigen::MatrixXd::Identity(info.rows(), info.cols()));
    }
  }
  auto prior = [&](int block, int size) {
    auto it = prior_of.find(block);
    if (it != prior_of.end()) return it->second;
    return Eigen::MatrixXd(kFlatVariance *
                           Eigen::MatrixXd::Identity(size, size));
  };
  const int num_sensors = static_cast<int>(graph->sensors.size());
  walk_of_.assign(num_sensors, -1);
  clone_of_.assign(num_sensors, -1);
  correction_of_.assign(num_sensors, -1);
  correction_prior_.assign(num_sensors, Eigen::MatrixXd());
  int offset = n_;
  for (int s = 0; s < num_sensors; ++s) {
    const SensorBlocks& b = graph->sensors[s];
    if (b.bias_model != ParameterModel::kRandomWalk ||
        b.num_bias_blocks() == 0) {
      continue;
    }
    Walk w;
    w.sensor = s;
    w.offset = offset;
    w.size = b.bias_dim;
    w.prior = prior(b.bias_block[0], b.bias_dim);
    w.q = Eigen::MatrixXd::Zero(b.bias_dim, b.bias_dim);
    if (b.num_bias_blocks() > 1 && walk_from.count(b.bias_block[0]) > 0) {
      w.q = walk_from[b.bias_block[0]] / (b.bias_times[1] - b.bias_times[0]);
    }
    walk_of_[s] = static_cast<int>(walks_.size());
    walks_.push_back(w);
    offset += b.bias_dim;
  }
  for (int s = 0; s < num_sensors; ++s) {
    const SensorBlocks& b = graph->sensors[s];
    if (b.bias_model != ParameterModel::kConstant || !b.bias_estimated ||
        b.num_bias_blocks() == 0 || b.bias_block[0] < 0) {
      continue;
    }
    const ParameterBlock& block = problem.parameter(b.bias_block[0]);
    const auto it = prior_of.find(b.bias_block[0]);
    if (block.constant || block.TangentSize() != block.size ||
        it == prior_of.end()) {
      continue;  // held, or without a prior of its own
    }
    correction_of_[s] = offset;
    correction_prior_[s] = it->second;
    offset += b.bias_dim;
  }
  dyn_dim_ = offset;
  for (const MeasurementEntry& e : graph->measurements) {
    if (e.prev_state >= 0 && clone_of_[e.sensor] < 0) {
      clone_of_[e.sensor] = offset;
      offset += n_;
    }
  }
  s_dim_ = offset;
}

Eigen::MatrixXd FilterLayout::InitialCovariance() const {
  const LeastSquares& problem = *graph_->problem;
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(s_dim_, s_dim_);
  P.topLeftCorner(n_, n_) =
      PriorCovariance(*problem.residual(graph_->prior).cost);
  for (const Walk& w : walks_) {
    P.block(w.offset, w.offset, w.size, w.size) = w.prior;
  }
  for (size_t s = 0; s < correction_of_.size(); ++s) {
    const int c = correction_of_[s];
    if (c < 0) continue;
    const int size = static_cast<int>(correction_prior_[s].rows());
    P.block(c, c, size, size) = correction_prior_[s];
  }
  for (int s = 0; s < static_cast<int>(clone_of_.size()); ++s) {
    const int c = clone_of_[s];
    if (c < 0) continue;
    P.block(c, 0, n_, n_) = P.topLeftCorner(n_, n_);
    P.block(0, c, n_, n_) = P.topLeftCorner(n_, n_);
    for (int s2 = 0; s2 < static_cast<int>(clone_of_.size()); ++s2) {
      if (clone_of_[s2] >= 0) {
        P.block(c, clone_of_[s2], n_, n_) = P.topLeftCorner(n_, n_);
      }
    }
  }
  return P;
}

bool FilterLayout::EvaluateRow(const MeasurementEntry& e,
                               const Eigen::VectorXd& s, double* r,
                               Eigen::Ref<Eigen::MatrixXd> J) const {
  return Evaluate(e, s, r, &J);
}

bool FilterLayout::EvaluateRow(const MeasurementEntry& e,
                               const Eigen::VectorXd& s, double* r) const {
  return Evaluate(e, s, r, nullptr);
}

bool FilterLayout::Evaluate(const MeasurementEntry& e, const Eigen::VectorXd& s,
                            double* r, Eigen::Ref<Eigen::MatrixXd>* J) const {
  const LeastSquares& problem = *graph_->problem;
  const ResidualBlock& res = problem.residual(e.residual);
  const int m = res.cost->num_residuals();
  const int nb = problem.num_blocks(e.residual);
  const int* blocks = problem.blocks(e.residual);
  // Each block's value and its columns in zeta (-1: none).
  const double* values[4];
  int column[4];
  const SensorBlocks& b = graph_->sensors[e.sensor];
  int k = 0;
  if (e.prev_state >= 0) {
    values[k] = s.data() + clone_of_[e.sensor];
    column[k++] = clone_of_[e.sensor];
  }
  values[k] = s.data();
  column[k++] = 0;
  double corrected[2];
  if (b.bias_model == ParameterModel::kRandomWalk) {
    const Walk& w = walks_[walk_of_[e.sensor]];
    values[k] = s.data() + w.offset;
    column[k++] = w.offset;
  } else if (correction_of_[e.sensor] >= 0) {
    // The held value plus the filter's correction.
    const int c = correction_of_[e.sensor];
    const double* held = problem.parameter(blocks[k]).data;
    for (int i = 0; i < b.bias_dim; ++i) corrected[i] = held[i] + s[c + i];
    values[k] = corrected;
    column[k++] = c;
  }
  for (; k < nb; ++k) {
    values[k] = problem.parameter(blocks[k]).data;
    column[k] = -1;  // held at its value
  }
  RowMajor* jac = jac_;
  double* jac_ptr[4] = {nullptr, nullptr, nullptr, nullptr};
  if (J != nullptr) {
    for (int i = 0; i < nb; ++i) {
      if (column[i] < 0) continue;
      jac[i].resize(m, problem.parameter(blocks[i]).size);
      jac_ptr[i] = jac[i].data();
    }
  }
  if (!res.cost->Evaluate(values, r, J != nullptr ? jac_ptr : nullptr)) {
    return false;
  }
  for (int i = 0; i < m; ++i) {
    if (!std::isfinite(r[i])) return false;
  }
  if (J == nullptr) return true;
  J->setZero();
  for (int i = 0; i < nb; ++i) {
    if (column[i] < 0) continue;
    if (!jac[i].allFinite()) return false;
    J->middleCols(column[i], jac[i].cols()) += jac[i];
  }
  return true;
}

}  // namespace fgs
