#include "solver/scale_log_det.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "Eigen/Cholesky"
#include "Eigen/Eigenvalues"
#include "ceres/cost_function.h"

namespace fgs {
namespace {

using RowMajor =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// r(k) = sqrt(2 (L log(1 + k) + C)), C = 10 L.
class LogDetCost : public ceres::CostFunction {
 public:
  explicit LogDetCost(double leverage) : leverage_(leverage) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->push_back(1);
  }
  void set_leverage(double leverage) { leverage_ = leverage; }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double one_k = 1.0 + parameters[0][0];
    if (!(one_k > 0.0)) return false;
    const double inner = leverage_ * (std::log(one_k) + 10.0);
    if (!(inner > 0.0)) {
      // Beyond the term's range (1 + k below e^-10): flat at zero.
      residuals[0] = 0.0;
      if (jacobians != nullptr && jacobians[0] != nullptr) {
        jacobians[0][0] = 0.0;
      }
      return true;
    }
    residuals[0] = std::sqrt(2.0 * inner);
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      jacobians[0][0] = leverage_ / (one_k * residuals[0]);
    }
    return true;
  }

 private:
  double leverage_;
};

bool IsCalibration(const ParameterBlock& b) {
  return b.kind == BlockKind::kBias || b.kind == BlockKind::kScale;
}

// A scaled row's mean correction E[r] - r(x^) over its states' spread, by
// the sigma points x^ +- s_j of their covariance (S S^T = cov):
//   (1/2) sum_j (r(x^ + s_j) + r(x^ - s_j) - 2 r(x^)).
// states: the row's blocks (indices into its block list) that cov covers,
// at x_offset in it. The values are put back exactly. False if a point
// cannot be evaluated.
bool MeanCorrection(const LeastSquares& problem, int i,
                    const std::vector<int>& states,
                    const std::vector<int>& x_offset,
                    const Eigen::MatrixXd& cov, std::vector<double>* corr) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  if (eig.info() != Eigen::Success) return false;
  const Eigen::MatrixXd S =
      eig.eigenvectors() *
      eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
  const int m = problem.residual(i).cost->num_residuals();
  const int* blocks = problem.blocks(i);
  std::vector<double> base(m), plus(m), minus(m), held;
  for (int k : states) {
    const ParameterBlock& b = problem.parameter(blocks[k]);
    held.insert(held.end(), b.data, b.data + b.size);
  }
  auto at = [&](const Eigen::VectorXd& d, double sign, double* r) {
    for (size_t a = 0; a < states.size(); ++a) {
      const ParameterBlock& b = problem.parameter(blocks[states[a]]);
      for (int c = 0, f = 0; c < b.size; ++c) {
        if (!b.IsFixed(c)) b.data[c] += sign * d[x_offset[a] + f++];
      }
    }
    const bool evaluated = problem.Evaluate(i, r, nullptr);
    size_t o = 0;
    for (int k : states) {
      const ParameterBlock& b = problem.parameter(blocks[k]);
      std::copy(held.begin() + o, held.begin() + o + b.size, b.data);
      o += b.size;
    }
    return evaluated;
  };
  if (!problem.Evaluate(i, base.data(), nullptr)) return false;
  corr->assign(m, 0.0);
  for (int j = 0; j < S.cols(); ++j) {
    const Eigen::VectorXd col = S.col(j);
    if (!at(col, 1.0, plus.data()) || !at(col, -1.0, minus.data())) {
      return false;
    }
    for (int e = 0; e < m; ++e) {
      (*corr)[e] += 0.5 * (plus[e] + minus[e] - 2.0 * base[e]);
    }
  }
  return true;
}

}  // namespace

ScaleLeverage ComputeScaleLeverage(const LeastSquares& problem,
                                   const Ordering& ordering,
                                   const BlockQr& qr) {
  ScaleLeverage out;
  std::map<int, int> scale_of_sensor;  // sensor -> index into out
  std::vector<int> calibration;        // ordering positions
  for (int i = 0; i < ordering.num_blocks(); ++i) {
    const ParameterBlock& b = problem.parameter(ordering.block(i));
    if (!IsCalibration(b) || b.TangentSize() == 0) continue;
    calibration.push_back(i);
    if (b.kind == BlockKind::kScale && b.size == 1) {
      scale_of_sensor[b.sensor] = static_cast<int>(out.scale_blocks.size());
      out.scale_blocks.push_back(ordering.block(i));
      out.leverage.push_back(0.0);
    }
  }
  if (out.scale_blocks.empty()) return out;
  // The calibration's joint covariance P_tt, and its inverse.
  std::vector<int> t_offset(1, 0);
  for (int p : calibration)
    t_offset.push_back(t_offset.back() + ordering.sizes()[p]);
  const int dt = t_offset.back();
  Eigen::MatrixXd P_tt(dt, dt);
  P_tt.setZero();
  for (size_t a = 0; a < calibration.size(); ++a) {
    for (size_t b = a; b < calibration.size(); ++b) {
      const int pa = calibration[a], pb = calibration[b];
      const double* block = qr.CovarianceBlock(pa, pb);
      if (block == nullptr) continue;
      const Eigen::Map<const Eigen::MatrixXd> m(block, ordering.sizes()[pa],
                                                ordering.sizes()[pb]);
      P_tt.block(t_offset[a], t_offset[b], m.rows(), m.cols()) = m;
      P_tt.block(t_offset[b], t_offset[a], m.cols(), m.rows()) = m.transpose();
    }
  }
  const Eigen::LDLT<Eigen::MatrixXd> tt(P_tt);
  if (tt.info() != Eigen::Success) return out;

  // L_s summed part by part (a log each), then over every rank's parts in
  // order (core/exchange.h): the same bits at every rank count.
  const int num_scales = static_cast<int>(out.scale_blocks.size());
  std::vector<double> per_part(
      static_cast<size_t>(ordering.num_parts()) * num_scales, 0.0);
  std::vector<double> r;
  for (int part = 0; part < ordering.num_parts(); ++part) {
    for (int i : ordering.part_residuals(part)) {
      const ResidualBlock& res = problem.residual(i);
      if (!res.active || res.kind != ResidualKind::kMeasurement) continue;
      const auto s = scale_of_sensor.find(res.sensor);
      if (s == scale_of_sensor.end()) continue;
      const int m = res.cost->num_residuals();
      const int nb = problem.num_blocks(i);
      const int* blocks = problem.blocks(i);
      // The Jacobian in the row's free state-like blocks.
      std::vector<RowMajor> full(nb);
      std::vector<double*> ptr(nb, nullptr);
      std::vector<int> states;  // indices k into the row's blocks
      for (int k = 0; k < nb; ++k) {
        const ParameterBlock& b = problem.parameter(blocks[k]);
        if (ordering.position(blocks[k]) < 0 || IsCalibration(b)) continue;
        full[k].resize(m, b.size);
        ptr[k] = full[k].data();
        states.push_back(k);
      }
      if (states.empty()) continue;
      r.resize(m);
      if (!problem.Evaluate(i, r.data(), ptr.data())) continue;
      std::vector<int> x_offset(1, 0), x_pos;
      for (int k : states) {
        const int p = ordering.position(blocks[k]);
        x_pos.push_back(p);
        x_offset.push_back(x_offset.back() + ordering.sizes()[p]);
      }
      const int dx = x_offset.back();
      Eigen::MatrixXd J(m, dx);
      for (size_t a = 0; a < states.size(); ++a) {
        const ParameterBlock& b = problem.parameter(blocks[states[a]]);
        for (int c = 0, f = 0; c < b.size; ++c) {
          if (!b.IsFixed(c)) J.col(x_offset[a] + f++) = full[states[a]].col(c);
        }
      }
      // P_xx and P_xt from the marginal blocks.
      Eigen::MatrixXd P_xx = Eigen::MatrixXd::Zero(dx, dx);
      Eigen::MatrixXd P_xt = Eigen::MatrixXd::Zero(dx, dt);
      for (size_t a = 0; a < x_pos.size(); ++a) {
        for (size_t b = 0; b < x_pos.size(); ++b) {
          const int pa = std::min(x_pos[a], x_pos[b]);
          const int pb = std::max(x_pos[a], x_pos[b]);
          const double* block = qr.CovarianceBlock(pa, pb);
          if (block == nullptr) continue;
          const Eigen::Map<const Eigen::MatrixXd> mm(
              block, ordering.sizes()[pa], ordering.sizes()[pb]);
          if (x_pos[a] <= x_pos[b]) {
            P_xx.block(x_offset[a], x_offset[b], mm.rows(), mm.cols()) = mm;
          } else {
            P_xx.block(x_offset[a], x_offset[b], mm.cols(), mm.rows()) =
                mm.transpose();
          }
        }
        for (size_t c = 0; c < calibration.size(); ++c) {
          const int pa = x_pos[a], pc = calibration[c];
          const double* block =
              qr.CovarianceBlock(std::min(pa, pc), std::max(pa, pc));
          if (block == nullptr) continue;
          const Eigen::Map<const Eigen::MatrixXd> mm(
              block, ordering.sizes()[std::min(pa, pc)],
              ordering.sizes()[std::max(pa, pc)]);
          P_xt.block(x_offset[a], t_offset[c], ordering.sizes()[pa],
                     ordering.sizes()[pc]) =
              pa < pc ? Eigen::MatrixXd(mm) : Eigen::MatrixXd(mm.transpose());
        }
      }
      const Eigen::MatrixXd conditional =
          P_xx - P_xt * tt.solve(P_xt.transpose());
      const double trace = (J * conditional * J.transpose()).trace();
      if (std::isfinite(trace) && trace > 0.0) {
        per_part[static_cast<size_t>(part) * num_scales + s->second] += trace;
      }
      std::vector<double> corr;
      if (MeanCorrection(problem, i, states, x_offset, conditional, &corr)) {
        out.corrections.emplace_back(i, std::move(corr));
      }
    }
  }
  ordering.SumParts(num_scales, per_part, out.leverage.data());
  return out;
}

void SetScaleLogDets(const ScaleLeverage& leverage, LeastSquares* problem) {
  problem->ClearMeanCorrections();
  for (const auto& [i, c] : leverage.corrections) {
    problem->SetMeanCorrection(i, c);
  }
  for (size_t s = 0; s < leverage.scale_blocks.size(); ++s) {
    const int block = leverage.scale_blocks[s];
    bool found = false;
    for (int i = 0; i < problem->num_residual_blocks(); ++i) {
      ResidualBlock& res = problem->residual(i);
      if (res.kind != ResidualKind::kScaleLogDet ||
          problem->blocks(i)[0] != block) {
        continue;
      }
      static_cast<LogDetCost*>(res.cost.get())
          ->set_leverage(leverage.leverage[s]);
      res.active = true;
      found = true;
    }
    if (found) continue;
    ResidualBlock tag;
    tag.kind = ResidualKind::kScaleLogDet;
    tag.sensor = problem->parameter(block).sensor;
    tag.source = problem->parameter(block).source;
    problem->AddResidualBlock(new LogDetCost(leverage.leverage[s]), nullptr,
                              {block}, tag);
  }
}

void DeactivateScaleLogDets(LeastSquares* problem) {
  for (int i = 0; i < problem->num_residual_blocks(); ++i) {
    ResidualBlock& res = problem->residual(i);
    if (res.kind == ResidualKind::kScaleLogDet) res.active = false;
  }
}

}  // namespace fgs
