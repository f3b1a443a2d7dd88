#include "solver/core/fit_report.h"

#include <cmath>
#include <cstdio>
#include <map>

#include "Eigen/Cholesky"
#include "factors/angles.h"
#include "factors/linear_factor.h"
#include "problems/metrics.h"
#include "solver/core/parallel_for.h"

namespace fgs {
namespace {

using RowMajor =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3g", v);
  return buf;
}

std::string GroupName(const LeastSquares& problem, const ResidualBlock& r) {
  auto sensor = [&]() {
    return r.sensor >= 0 &&
                   r.sensor < static_cast<int>(problem.sensor_names.size())
               ? problem.sensor_names[r.sensor]
               : "sensor " + std::to_string(r.sensor);
  };
  switch (r.kind) {
    case ResidualKind::kMeasurement:
      return sensor();
    case ResidualKind::kMotion:
      return "motion";
    case ResidualKind::kRandomWalk:
      return "random walk of " + sensor();
    case ResidualKind::kStatePrior:
    case ResidualKind::kParameterPrior:
      return "priors";
    case ResidualKind::kScaleLogDet:
      return "scale log det";
  }
  return "other";
}

// One residual's values and its Jacobian's free columns on the ordered
// blocks, kept across residuals so that the report allocates nothing per
// residual once the sizes have been seen.
struct RowScratch {
  std::vector<RowMajor> full;
  std::vector<double*> ptr;
  std::vector<double> r;
  std::vector<Eigen::MatrixXd> jac;  // the free columns, by ordered block
  std::vector<int> pos;              // their positions in the ordering
  Eigen::MatrixXd js;
};

// Evaluates residual i into s->r, with the Jacobians if `jacobians`; false
// if it cannot be evaluated.
bool EvaluateRow(const LeastSquares& problem, const Ordering& ordering, int i,
                 bool jacobians, RowScratch* s) {
  const int m = problem.residual(i).cost->num_residuals();
  const int nb = problem.num_blocks(i);
  const int* blocks = problem.blocks(i);
  s->r.resize(m);
  s->pos.clear();
  if (!jacobians) return problem.Evaluate(i, s->r.data(), nullptr);
  if (static_cast<int>(s->full.size()) < nb) {
    s->full.resize(nb);
    s->jac.resize(nb);
  }
  s->ptr.assign(nb, nullptr);
  for (int k = 0; k < nb; ++k) {
    if (ordering.position(blocks[k]) < 0) continue;
    s->full[k].resize(m, problem.parameter(blocks[k]).size);
    s->ptr[k] = s->full[k].data();
  }
  if (!problem.Evaluate(i, s->r.data(), s->ptr.data())) return false;
  for (int k = 0; k < nb; ++k) {
    if (s->ptr[k] == nullptr) continue;
    const ParameterBlock& b = problem.parameter(blocks[k]);
    Eigen::MatrixXd& j = s->jac[s->pos.size()];
    j.resize(m, b.TangentSize());
    for (int c = 0, f = 0; c < b.size; ++c) {
      if (!b.IsFixed(c)) j.col(f++) = s->full[k].col(c);
    }
    s->pos.push_back(ordering.position(blocks[k]));
  }
  return true;
}

// trace(J Sigma J^T) of the row in *s (EvaluateRow with its Jacobians) over
// the ordered blocks it touches.
double Leverage(const Ordering& ordering, const BlockQr& qr, RowScratch* s) {
  double trace = 0.0;
  for (size_t a = 0; a < s->pos.size(); ++a) {
    for (size_t b = 0; b < s->pos.size(); ++b) {
      const int pa = s->pos[a], pb = s->pos[b];
      const double* block =
          qr.CovarianceBlock(std::min(pa, pb), std::max(pa, pb));
      if (block == nullptr) continue;
      const int sa = ordering.sizes()[std::min(pa, pb)];
      const int sb = ordering.sizes()[std::max(pa, pb)];
      const Eigen::Map<const Eigen::MatrixXd> sigma(block, sa, sb);
      // Sigma_ab with a the earlier block: trace(J_a Sigma_ab J_b^T), or
      // with its transpose.
      if (pa <= pb) {
        s->js.noalias() = s->jac[a] * sigma;
      } else {
        s->js.noalias() = s->jac[a] * sigma.transpose();
      }
      trace += s->js.cwiseProduct(s->jac[b]).sum();
    }
  }
  return trace;
}

void Misfits(const LeastSquares& problem, FitReport* report) {
  for (int i = 0; i < problem.num_residual_blocks(); ++i) {
    const ResidualBlock& r = problem.residual(i);
    if (r.kind != ResidualKind::kParameterPrior || !r.active) continue;
    const ParameterBlock& b = problem.parameter(problem.blocks(i)[0]);
    if (b.kind != BlockKind::kBias && b.kind != BlockKind::kScale) continue;
    const auto* prior = dynamic_cast<const LinearFactor*>(r.cost.get());
    if (prior == nullptr || prior->blocks().size() != 1) continue;
    const LinearFactor::Block& lb = prior->blocks()[0];
    const Eigen::MatrixXd info = lb.jacobian.transpose() * lb.jacobian;
    const Eigen::MatrixXd cov =
        info.ldlt().solve(Eigen::MatrixXd::Identity(info.rows(), info.cols()));
    for (int c = 0; c < b.size; ++c) {
      double d = b.data[c] - lb.x0[c];
      if (b.IsAngle(c)) d = WrapAngle(d);
      const double z = std::abs(d) / std::sqrt(cov(c, c));
      if (!(z > kMisfitSigmas)) continue;
      ParameterMisfit m;
      m.name = problem.Label(problem.blocks(i)[0]) +
               (b.size > 1 ? " (component " + std::to_string(c + 1) + ")"
                           : std::string());
      m.sigmas = z;
      report->misfits.push_back(m);
    }
  }
}

}  // namespace

FitReport MakeFitReport(const LeastSquares& problem, const Ordering& ordering,
                        const BlockQr* qr) {
  // Each residual's |r|^2 and leverage, part by part on the ordering's
  // threads; then summed into the groups in residual order.
  const int n = problem.num_residual_blocks();
  std::vector<double> chi2(n, 0.0), leverage(n, 0.0);
  std::vector<char> evaluated(n, 0);
  ParallelFor(
      ordering.partition().num_threads, ordering.num_parts(), [&](int p) {
        RowScratch s;
        for (int i : ordering.part_residuals(p)) {
          const ResidualBlock& res = problem.residual(i);
          if (!res.active) continue;
          // One evaluation gives both; without Jacobians where
          // they cannot be had (no leverage then).
          const bool with_j =
              qr != nullptr && EvaluateRow(problem, ordering, i, true, &s);
          if (!with_j && !EvaluateRow(problem, ordering, i, false, &s))
            continue;
          evaluated[i] = 1;
          for (double v : s.r) chi2[i] += v * v;
          if (with_j) leverage[i] = Leverage(ordering, *qr, &s);
        }
      });
  // The tail's residuals (the shared calibration's priors) are every
  // rank's: counted on rank 0 only.
  const Exchange* exchange = ordering.exchange();
  const bool distributed = exchange != nullptr && exchange->size() > 1;
  std::vector<char> skip(n, 0);
  if (distributed && exchange->rank() != 0) {
    for (int i : ordering.part_residuals(ordering.num_parts() - 1)) skip[i] = 1;
  }
  FitReport report;
  std::map<std::string, int> index;
  for (int i = 0; i < n; ++i) {
    const ResidualBlock& res = problem.residual(i);
    if (!res.active || skip[i]) continue;
    const std::string name = GroupName(problem, res);
    auto it = index.find(name);
    if (it == index.end()) {
      it = index.emplace(name, static_cast<int>(report.groups.size())).first;
      report.groups.emplace_back();
      report.groups.back().name = name;
    }
    if (!evaluated[i]) continue;
    FitGroup& g = report.groups[it->second];
    g.chi2 += chi2[i];
    g.residuals += res.cost->num_residuals();
    g.robust = g.robust || res.loss != nullptr;
    g.leverage += leverage[i];
  }
  if (distributed) {
    // Every rank's groups, by name in the order they first came (rank by
    // rank: the logs' order), their sums added in rank order.
    std::string names;
    std::vector<double> values;
    for (const FitGroup& g : report.groups) {
      names += g.name + "\n";
      values.insert(values.end(), {static_cast<double>(g.residuals), g.chi2,
                                   g.leverage, g.robust ? 1.0 : 0.0});
    }
    std::vector<std::string> all_names;
    std::vector<double> all_values;
    exchange->AllGatherText(names, &all_names);
    exchange->AllGather(values, &all_values);
    report.groups.clear();
    index.clear();
    size_t at = 0;
    for (const std::string& text : all_names) {
      size_t begin = 0;
      for (size_t end = text.find('\n'); end != std::string::npos;
           begin = end + 1, end = text.find('\n', begin)) {
        const std::string name = text.substr(begin, end - begin);
        auto it = index.find(name);
        if (it == index.end()) {
          it =
              index.emplace(name, static_cast<int>(report.groups.size())).first;
          report.groups.emplace_back();
          report.groups.back().name = name;
        }
        FitGroup& g = report.groups[it->second];
        g.residuals += static_cast<int>(all_values[at]);
        g.chi2 += all_values[at + 1];
        g.leverage += all_values[at + 2];
        g.robust = g.robust || all_values[at + 3] != 0.0;
        at += 4;
      }
    }
  }
  for (FitGroup& g : report.groups) {
    const double dof = g.dof();
    if (!(dof > 0.5)) continue;
    g.low = ChiSquareQuantile(0.0005, dof) / dof;
    g.high = ChiSquareQuantile(0.9995, dof) / dof;
    const double v = g.normalized();
    g.outside = !g.robust && (v < g.low || v > g.high);
    g.far = g.outside && (v > kFarFactor || v < 1.0 / kFarFactor);
  }
  Misfits(problem, &report);
  return report;
}

std::vector<std::string> FitReport::Lines() const {
  std::vector<std::string> lines;
  for (const FitGroup& g : groups) {
    std::string line = g.name + ": chi2/dof " + Num(g.normalized()) + " (" +
                       std::to_string(g.residuals) + " residuals, dof " +
                       Num(g.dof()) + ")";
    if (g.robust) {
      line += ", robust loss: not judged";
    } else if (g.dof() > 0.5) {
      line += std::string(g.outside ? ", OUTSIDE" : ", inside") +
              " its 99.9 % range [" + Num(g.low) + ", " + Num(g.high) + "]";
    }
    lines.push_back(line);
  }
  return lines;
}

std::vector<std::string> FitReport::Warnings() const {
  std::vector<std::string> warnings;
  for (const FitGroup& g : groups) {
    if (!g.far) continue;
    warnings.push_back(
        g.name + " does not fit: chi2/dof " + Num(g.normalized()) +
        " is far outside its 99.9 % range [" + Num(g.low) + ", " + Num(g.high) +
        "] (" +
        (g.normalized() > 1.0 ? "the data disagree with the model or its noise"
                              : "the noise is far larger than the data show") +
        ")");
  }
  for (const ParameterMisfit& m : misfits) {
    warnings.push_back(m.name + " is " + Num(m.sigmas) +
                       " prior standard deviations from its prior mean: a "
                       "misfit of the model, not a calibration");
  }
  return warnings;
}

}  // namespace fgs
