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

// trace(J Sigma J^T) of residual i over the ordered blocks it touches.
double Leverage(const LeastSquares& problem, const Ordering& ordering,
                const BlockQr& qr, int i) {
  const int m = problem.residual(i).cost->num_residuals();
  const int nb = problem.num_blocks(i);
  const int* blocks = problem.blocks(i);
  std::vector<RowMajor> full(nb);
  std::vector<double*> ptr(nb, nullptr);
  for (int k = 0; k < nb; ++k) {
    if (ordering.position(blocks[k]) < 0) continue;
    full[k].resize(m, problem.parameter(blocks[k]).size);
    ptr[k] = full[k].data();
  }
  std::vector<double> r(m);
  if (!problem.Evaluate(i, r.data(), ptr.data())) return 0.0;
  // The free columns of each, and their positions.
  std::vector<Eigen::MatrixXd> jac;
  std::vector<int> pos;
  for (int k = 0; k < nb; ++k) {
    if (ptr[k] == nullptr) continue;
    const ParameterBlock& b = problem.parameter(blocks[k]);
    Eigen::MatrixXd j(m, b.TangentSize());
    for (int c = 0, f = 0; c < b.size; ++c) {
      if (!b.IsFixed(c)) j.col(f++) = full[k].col(c);
    }
    jac.push_back(j);
    pos.push_back(ordering.position(blocks[k]));
  }
  double trace = 0.0;
  for (size_t a = 0; a < jac.size(); ++a) {
    for (size_t b = 0; b < jac.size(); ++b) {
      const int pa = pos[a], pb = pos[b];
      const double* block =
          qr.CovarianceBlock(std::min(pa, pb), std::max(pa, pb));
      if (block == nullptr) continue;
      const int sa = ordering.sizes()[std::min(pa, pb)];
      const int sb = ordering.sizes()[std::max(pa, pb)];
      const Eigen::Map<const Eigen::MatrixXd> s(block, sa, sb);
      // Sigma_ab with a the earlier block: J_a Sigma_ab J_b^T, or its
      // transpose.
      if (pa <= pb) {
        trace += (jac[a] * s * jac[b].transpose()).trace();
      } else {
        trace += (jac[a] * s.transpose() * jac[b].transpose()).trace();
      }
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
  ParallelFor(ordering.partition().num_threads, ordering.num_parts(),
              [&](int p) {
                std::vector<double> r;
                for (int i : ordering.part_residuals(p)) {
                  const ResidualBlock& res = problem.residual(i);
                  if (!res.active) continue;
                  r.resize(res.cost->num_residuals());
                  if (!problem.Evaluate(i, r.data(), nullptr)) continue;
                  evaluated[i] = 1;
                  for (double v : r) chi2[i] += v * v;
                  if (qr != nullptr) {
                    leverage[i] = Leverage(problem, ordering, *qr, i);
                  }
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
