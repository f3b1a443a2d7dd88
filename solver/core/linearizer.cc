#include "solver/core/linearizer.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <map>
#include <set>

#include "factors/angles.h"
#include "glog/logging.h"
#include "solver/core/parallel_for.h"
#include "solver/core/robust_loss.h"

namespace fgs {

namespace {

bool IsShared(const LeastSquares& problem, int block) {
  const BlockKind kind = problem.parameter(block).kind;
  return kind == BlockKind::kBias || kind == BlockKind::kScale;
}

// A residual of a log: one with a block that is not shared.
bool OfALog(const LeastSquares& problem, int r) {
  for (int k = 0; k < problem.num_blocks(r); ++k) {
    if (!IsShared(problem, problem.blocks(r)[k])) return true;
  }
  return false;
}

// The position of a residual's first ordered block, or INT_MAX.
int FirstOrdered(const LeastSquares& problem, const std::vector<int>& position,
                 int r) {
  int first = INT_MAX;
  for (int k = 0; k < problem.num_blocks(r); ++k) {
    const int pos = position[problem.blocks(r)[k]];
    if (pos >= 0) first = std::min(first, pos);
  }
  return first;
}

struct Partition {
  BlockPartition partition;
  std::map<int, int> segment_of_source;  // each log's segment
};

// The tail is the run of constant biases and scales at the end (all of the
// blocks, if that is all there is). The segments are the runs of one log's
// (source's) blocks before it, and an empty run for each log with rows but
// no block before the tail (its states held, by a full truth), in log
// order among the others when they are in log order; runs are joined where
// a residual spans two.
Partition FindPartition(const LeastSquares& problem,
                        const std::vector<int>& blocks,
                        const std::vector<int>& position, int num_threads) {
  const int n = static_cast<int>(blocks.size());
  int tail = n;
  while (tail > 0 && IsShared(problem, blocks[tail - 1])) --tail;
  // The runs, as (log, first block), ascending in their first block.
  std::vector<std::pair<int, int>> runs;
  for (int i = 0; i < tail; ++i) {
    const int source = problem.parameter(blocks[i]).source;
    if (runs.empty() || runs.back().first != source)
      runs.push_back({source, i});
  }
  // (Runs split where the log changes, so sorted means each log once.)
  const bool in_log_order = std::is_sorted(runs.begin(), runs.end());
  if (in_log_order) {
    std::set<int> empty;
    for (int r = 0; r < problem.num_residual_blocks(); ++r) {
      if (FirstOrdered(problem, position, r) < tail || !OfALog(problem, r)) {
        continue;
      }
      const int source = problem.residual(r).source;
      const auto at = std::lower_bound(runs.begin(), runs.end(),
                                       std::make_pair(source, INT_MIN));
      if (at == runs.end() || at->first != source) empty.insert(source);
    }
    for (int source : empty) {
      auto at = std::lower_bound(runs.begin(), runs.end(),
                                 std::make_pair(source, INT_MIN));
      const int begin = at == runs.end() ? tail : at->second;
      runs.insert(at, {source, begin});
    }
  }
  if (runs.empty()) runs.push_back({0, 0});  // one empty segment
  // The run of each block before the tail: the last that begins at or
  // before it (an empty run begins where the next one does).
  std::vector<int> run_begin;
  for (const auto& run : runs) run_begin.push_back(run.second);
  auto run_of = [&](int pos) {
    return static_cast<int>(
               std::upper_bound(run_begin.begin(), run_begin.end(), pos) -
               run_begin.begin()) -
           1;
  };
  std::vector<char> join(runs.size(), 0);
  for (int r = 0; r < problem.num_residual_blocks(); ++r) {
    int lo = INT_MAX, hi = -1;  // the runs of its blocks
    for (int k = 0; k < problem.num_blocks(r); ++k) {
      const int pos = position[problem.blocks(r)[k]];
      if (pos < 0 || pos >= tail) continue;
      lo = std::min(lo, run_of(pos));
      hi = std::max(hi, run_of(pos));
    }
    for (int s = lo; s < hi; ++s) join[s] = 1;
  }
  Partition out;
  BlockPartition& partition = out.partition;
  for (size_t s = 0; s < runs.size(); ++s) {
    if (s == 0 || !join[s - 1])
      partition.segment_begin.push_back(runs[s].second);
    out.segment_of_source.emplace(
        runs[s].first, static_cast<int>(partition.segment_begin.size()) - 1);
  }
  partition.segment_begin[0] = 0;
  partition.tail_begin = tail;
  partition.num_threads = std::max(1, num_threads);
  return out;
}

}  // namespace

Ordering::Ordering(const LeastSquares& problem, std::vector<int> blocks,
                   int num_threads, const Exchange* exchange)
    : blocks_(std::move(blocks)),
      position_(problem.num_parameter_blocks(), -1) {
  offsets_.assign(1, 0);
  for (size_t i = 0; i < blocks_.size(); ++i) {
    const ParameterBlock& b = problem.parameter(blocks_[i]);
    CHECK_EQ(position_[blocks_[i]], -1) << "a block ordered twice";
    CHECK_GT(b.TangentSize(), 0) << "a held block ordered";
    position_[blocks_[i]] = static_cast<int>(i);
    sizes_.push_back(b.TangentSize());
    offsets_.push_back(offsets_.back() + sizes_.back());
  }
  const Partition found =
      FindPartition(problem, blocks_, position_, num_threads);
  partition_ = found.partition;
  partition_.exchange = exchange;
  // Each residual of a log in its log's segment: the segment of its first
  // ordered block, else its log's (part 0 if the log has none); a residual
  // of shared blocks alone in the tail. So each log's rows stay with the
  // log (on its MPI rank), and the tail's are the same on every rank.
  const int tail_part = num_parts() - 1;
  const int tail_begin = partition_.tail_begin;
  std::vector<int> part_of(blocks_.size(), tail_part);
  for (int s = 0, i = 0; s < tail_part; ++s) {
    const int end =
        s + 1 < tail_part ? partition_.segment_begin[s + 1] : tail_begin;
    for (; i < end; ++i) part_of[i] = s;
  }
  part_residuals_.assign(num_parts(), {});
  for (int r = 0; r < problem.num_residual_blocks(); ++r) {
    const int first = FirstOrdered(problem, position_, r);
    int part = tail_part;
    if (first < tail_begin) {
      part = part_of[first];
    } else if (OfALog(problem, r)) {
      const auto it = found.segment_of_source.find(problem.residual(r).source);
      part = it != found.segment_of_source.end() ? it->second : 0;
    }
    part_residuals_[part].push_back(r);
  }
}

void Ordering::SumParts(int k, const std::vector<double>& per_part,
                        double* out) const {
  CHECK_EQ(per_part.size(), static_cast<size_t>(num_parts()) * k);
  const std::vector<double> segments(per_part.begin(), per_part.end() - k);
  const std::vector<double> tail(per_part.end() - k, per_part.end());
  SumOverParts(exchange(), k, segments, tail, out);
}

double Ordering::SquaredNorm(const Eigen::VectorXd& v) const {
  return PartwiseSum(
      [&](int at, int n) { return v.segment(at, n).squaredNorm(); });
}

double Ordering::SquaredNorm(const Eigen::VectorXd& v,
                             const Eigen::VectorXd& w) const {
  return PartwiseSum([&](int at, int n) {
    return v.segment(at, n).cwiseProduct(w.segment(at, n)).squaredNorm();
  });
}

double Ordering::PartwiseSum(
    const std::function<double(int at, int n)>& of_part) const {
  const int segments = num_parts() - 1;
  auto begin = [&](int p) {
    return p < segments ? partition_.segment_begin[p] : partition_.tail_begin;
  };
  std::vector<double> per_part(num_parts(), 0.0);
  for (int p = 0; p < num_parts(); ++p) {
    const int end = p < segments ? begin(p + 1) : num_blocks();
    per_part[p] = of_part(offset(begin(p)), offset(end) - offset(begin(p)));
  }
  double sum = 0.0;
  SumParts(1, per_part, &sum);
  return sum;
}

Status FaultStatus(const LeastSquares& problem, const Ordering& ordering,
                   const EvaluationFault& fault) {
  const Exchange* exchange = ordering.exchange();
  if (exchange == nullptr || exchange->size() == 1) {
    return problem.Fault(fault.residual, fault.what);
  }
  const std::string mine =
      fault.residual >= 0 ? problem.Fault(fault.residual, fault.what).message()
                          : std::string();
  return Status::Error(TextOf(exchange, fault.rank, mine));
}

Status UndeterminedStatus(const LeastSquares& problem, const Ordering& ordering,
                          const BlockQr& qr, int bad_block, int component,
                          int* problem_block) {
  std::string mine;
  if (bad_block >= 0) {
    mine = problem.Label(ordering.block(bad_block)) +
           " is not determined by the data and priors (component " +
           std::to_string(component + 1) + ")";
  }
  if (problem_block != nullptr) {
    *problem_block = bad_block >= 0 ? ordering.block(bad_block) : -1;
  }
  return Status::Error(TextOf(ordering.exchange(), qr.failed_rank(), mine));
}

namespace {

// The first fault of several parts', in residual order, and with an
// exchange, on the first rank with one.
EvaluationFault FirstFault(const Ordering& ordering,
                           const std::vector<EvaluationFault>& faults) {
  EvaluationFault first;
  for (const EvaluationFault& f : faults) {
    if (f.failed() && (!first.failed() || f.residual < first.residual)) {
      first = f;
    }
  }
  const Exchange* exchange = ordering.exchange();
  if (exchange == nullptr || exchange->size() == 1) return first;
  first.rank = FirstRankWith(exchange, first.failed());
  if (first.rank != exchange->rank()) first.residual = -1;
  return first;
}

EvaluationFault EvaluatePart(const LeastSquares& problem,
                             const std::vector<int>& residuals, double* cost) {
  // Summed in a local: *cost sits beside the other parts' (false sharing).
  std::vector<double> r;
  double sum = 0.0;
  *cost = 0.0;
  for (int i : residuals) {
    const ResidualBlock& res = problem.residual(i);
    if (!res.active) continue;
    r.resize(res.cost->num_residuals());
    if (!problem.Evaluate(i, r.data(), nullptr)) {
      return {i, "the residual is not finite"};
    }
    const double c = RobustCost(res.loss, static_cast<int>(r.size()), r.data());
    if (!std::isfinite(c)) return {i, "the cost is not finite"};
    sum += c;
  }
  *cost = sum;
  return {};
}

// Linearize over one part's residuals.
EvaluationFault LinearizePart(const LeastSquares& problem,
                              const Ordering& ordering,
                              const std::vector<int>& residuals, int part,
                              BlockQr* qr, double* cost,
                              const std::vector<double>* weights) {
  // Summed in a local: *cost sits beside the other parts' (false sharing).
  double sum = 0.0;
  *cost = 0.0;
  size_t values = 0;
  for (int i : residuals) {
    const ResidualBlock& res = problem.residual(i);
    if (!res.active) continue;
    int width = 1;
    for (int k = 0; k < problem.num_blocks(i); ++k) {
      width += problem.parameter(problem.blocks(i)[k]).size;
    }
    values += static_cast<size_t>(res.cost->num_residuals()) * width;
  }
  qr->Reserve(residuals.size(), values, part);
  // Buffers reused across residuals: the full Jacobians as Ceres writes
  // them (row-major), and the free columns of those with fixed components.
  std::vector<double> r, jac, reduced;
  std::vector<double*> jac_ptr;
  std::vector<int> which, cols;
  std::vector<const double*> used;
  for (int i : residuals) {
    const ResidualBlock& res = problem.residual(i);
    if (!res.active) continue;
    const int m = res.cost->num_residuals();
    const int nb = problem.num_blocks(i);
    const int* blocks = problem.blocks(i);
    r.resize(m);
    size_t size = 0, reduced_size = 0;
    for (int k = 0; k < nb; ++k) {
      const ParameterBlock& b = problem.parameter(blocks[k]);
      if (ordering.position(blocks[k]) < 0) continue;
      size += static_cast<size_t>(m) * b.size;
      if (b.fixed != 0) reduced_size += static_cast<size_t>(m) * b.size;
    }
    jac.resize(size);
    reduced.resize(reduced_size);
    jac_ptr.assign(nb, nullptr);
    which.clear();
    cols.clear();
    used.clear();
    size = 0;
    for (int k = 0; k < nb; ++k) {
      if (ordering.position(blocks[k]) < 0) continue;
      jac_ptr[k] = jac.data() + size;
      size += static_cast<size_t>(m) * problem.parameter(blocks[k]).size;
    }
    if (!problem.Evaluate(i, r.data(), jac_ptr.data())) {
      return {i, "the residual or its Jacobian is not finite"};
    }
    // The free columns; the robust loss then corrects them.
    reduced_size = 0;
    for (int k = 0; k < nb; ++k) {
      if (jac_ptr[k] == nullptr) continue;
      const ParameterBlock& b = problem.parameter(blocks[k]);
      const int free = b.TangentSize();
      double* j = jac_ptr[k];
      if (b.fixed != 0) {
        double* out = reduced.data() + reduced_size;
        for (int row = 0; row < m; ++row) {
          for (int c = 0, f = 0; c < b.size; ++c) {
            if (!b.IsFixed(c)) out[row * free + f++] = j[row * b.size + c];
          }
        }
        reduced_size += static_cast<size_t>(m) * free;
        j = out;
      }
      which.push_back(ordering.position(blocks[k]));
      cols.push_back(free);
      used.push_back(j);
    }
    double c = 0.0;
    if (res.loss != nullptr) {
      std::vector<double*> mutable_used(used.size());
      for (size_t k = 0; k < used.size(); ++k) {
        mutable_used[k] = const_cast<double*>(used[k]);
      }
      c = ApplyRobustLoss(*res.loss, m, r.data(), mutable_used.data(),
                          cols.data(), static_cast<int>(cols.size()));
    } else {
      for (int e = 0; e < m; ++e) c += 0.5 * r[e] * r[e];
    }
    if (!std::isfinite(c)) return {i, "the cost is not finite"};
    sum += c;
    if (weights != nullptr && (*weights)[i] != 1.0) {
      const double w = (*weights)[i];
      for (double& v : r) v *= w;
      for (size_t k = 0; k < used.size(); ++k) {
        double* j = const_cast<double*>(used[k]);
        for (int e = 0; e < m * cols[k]; ++e) j[e] *= w;
      }
    }
    qr->AddRows(which, used, r.data(), m, i, part);
  }
  *cost = sum;
  return {};
}

}  // namespace

EvaluationFault EvaluateCost(const LeastSquares& problem, double* cost) {
  std::vector<int> all(problem.num_residual_blocks());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  return EvaluatePart(problem, all, cost);
}

EvaluationFault EvaluateCost(const LeastSquares& problem,
                             const Ordering& ordering, double* cost) {
  const int parts = ordering.num_parts();
  std::vector<double> costs(parts, 0.0);
  std::vector<EvaluationFault> faults(parts);
  ParallelFor(ordering.partition().num_threads, parts, [&](int p) {
    faults[p] = EvaluatePart(problem, ordering.part_residuals(p), &costs[p]);
  });
  ordering.SumParts(1, costs, cost);
  return FirstFault(ordering, faults);
}

EvaluationFault Linearize(const LeastSquares& problem, const Ordering& ordering,
                          BlockQr* qr, double* cost,
                          const std::vector<double>* weights) {
  const int parts = ordering.num_parts();
  CHECK_EQ(parts, qr->num_parts()) << "a BlockQr of another partition";
  std::vector<double> costs(parts, 0.0);
  std::vector<EvaluationFault> faults(parts);
  ParallelFor(qr->num_threads(), parts, [&](int p) {
    faults[p] = LinearizePart(problem, ordering, ordering.part_residuals(p), p,
                              qr, &costs[p], weights);
  });
  // A fault anywhere first (the rows of a failed part are incomplete, and
  // sealing them is collective too).
  const EvaluationFault fault = FirstFault(ordering, faults);
  qr->FinishRows();
  ordering.SumParts(1, costs, cost);
  return fault;
}

bool CurvatureAlong(const LeastSquares& problem, const Ordering& ordering,
                    const BlockQr& qr, const Eigen::VectorXd& v, double* slope,
                    double* gauss_newton, double* second,
                    std::vector<Eigen::VectorXd>* r_vv, double* r_vv_norm2) {
  constexpr double h = 0.1;
  const std::vector<double> saved = SaveValues(problem, ordering);
  ApplyStep(h * v, problem, ordering);
  const int parts = qr.num_parts();
  std::vector<Eigen::Vector4d> sums(parts, Eigen::Vector4d::Zero());
  std::vector<char> ok(parts, 1);
  std::vector<double> per_part(5 * parts, 0.0);
  if (r_vv != nullptr) r_vv->assign(qr.num_input_groups(), Eigen::VectorXd());
  ParallelFor(qr.num_threads(), parts, [&](int p) {
    std::vector<double> r0, jv, r1;
    Eigen::Vector4d sum = Eigen::Vector4d::Zero();  // a local: no false sharing
    int first = 0, end = 0;
    qr.InputGroupRange(p, &first, &end);
    for (int g = first; g < end; ++g) {
      qr.InputRows(g, v, &r0, &jv);
      const int m = static_cast<int>(r0.size());
      double second_sum = 0.0;
      for (int e = 0; e < m; ++e) {
        sum[0] += r0[e] * jv[e];
        sum[1] += jv[e] * jv[e];
      }
      const int i = qr.input_tag(g);
      if (i < 0 || problem.residual(i).loss != nullptr) continue;
      r1.resize(m);
      if (!problem.Evaluate(i, r1.data(), nullptr)) {
        ok[p] = 0;
        return;
      }
      Eigen::VectorXd* w = r_vv != nullptr ? &(*r_vv)[g] : nullptr;
      if (w != nullptr) w->resize(m);
      for (int e = 0; e < m; ++e) {
        const double vv = 2.0 * (r1[e] - r0[e] - h * jv[e]) / (h * h);
        second_sum += r0[e] * vv;
        sum[3] += vv * vv;
        if (w != nullptr) (*w)[e] = vv;
      }
      sum[2] += second_sum;
    }
    sums[p] = sum;
  });
  RestoreValues(saved, problem, ordering);
  for (int p = 0; p < parts; ++p) {
    for (int c = 0; c < 4; ++c) per_part[5 * p + c] = sums[p][c];
    per_part[5 * p + 4] = ok[p] ? 0.0 : 1.0;
  }
  double total[5];
  ordering.SumParts(5, per_part, total);
  *slope = total[0];
  *gauss_newton = total[1];
  *second = total[2];
  if (r_vv_norm2 != nullptr) *r_vv_norm2 = total[3];
  return total[4] == 0.0;
}

double SlopeAlong(const Ordering& ordering, const BlockQr& qr,
                  const Eigen::VectorXd& a) {
  const int parts = qr.num_parts();
  std::vector<double> per_part(parts, 0.0);
  ParallelFor(qr.num_threads(), parts, [&](int p) {
    std::vector<double> r, ja;
    double sum = 0.0;  // a local: no false sharing
    int first = 0, end = 0;
    qr.InputGroupRange(p, &first, &end);
    for (int g = first; g < end; ++g) {
      qr.InputRows(g, a, &r, &ja);
      for (size_t e = 0; e < r.size(); ++e) sum += r[e] * ja[e];
    }
    per_part[p] = sum;
  });
  double total = 0.0;
  ordering.SumParts(1, per_part, &total);
  return total;
}

std::vector<double> SaveValues(const LeastSquares& problem,
                               const Ordering& ordering) {
  std::vector<double> values;
  values.reserve(ordering.dim());
  for (int b : ordering.blocks()) {
    const ParameterBlock& p = problem.parameter(b);
    values.insert(values.end(), p.data, p.data + p.size);
  }
  return values;
}

void RestoreValues(const std::vector<double>& values,
                   const LeastSquares& problem, const Ordering& ordering) {
  size_t o = 0;
  for (int b : ordering.blocks()) {
    const ParameterBlock& p = problem.parameter(b);
    std::copy(values.begin() + o, values.begin() + o + p.size, p.data);
    o += p.size;
  }
}

void ApplyStep(const Eigen::VectorXd& dx, const LeastSquares& problem,
               const Ordering& ordering) {
  for (int i = 0; i < ordering.num_blocks(); ++i) {
    const ParameterBlock& p = problem.parameter(ordering.block(i));
    const double* d = dx.data() + ordering.offset(i);
    for (int c = 0, f = 0; c < p.size; ++c) {
      if (p.IsFixed(c)) continue;
      double v = p.data[c] + d[f++];
      if (p.IsAngle(c)) v = WrapAngle(v);
      p.data[c] = v;
    }
  }
}

}  // namespace fgs
