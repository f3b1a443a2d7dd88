#include "solver/window_qr.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Core"
#include "glog/logging.h"

namespace fgs {
namespace {

using ConstMap = Eigen::Map<const Eigen::MatrixXd>;

// The largest block (a state, or a bias): Step's scratch.
constexpr int kMaxBlockSize = 16;

// The index of block b in the ascending list, which holds it.
int IndexOf(const std::vector<int>& blocks, int b) {
  return static_cast<int>(std::lower_bound(blocks.begin(), blocks.end(), b) -
                          blocks.begin());
}

}  // namespace

void HouseholderInPlace(double* a, int rows, int cols, int reduce) {
  const int steps = std::min(rows, reduce);
  for (int c = 0; c < steps; ++c) {
    double* v = a + static_cast<size_t>(c) * rows + c;
    const int len = rows - c;
    double sub = 0.0;  // the squared norm below the diagonal
    for (int i = 1; i < len; ++i) sub += v[i] * v[i];
    if (sub == 0.0) continue;  // already reduced
    const double norm = std::sqrt(v[0] * v[0] + sub);
    const double alpha = v[0] > 0.0 ? -norm : norm;
    // H = I - 2 u u^T / (u^T u),  u = x - alpha e_1,  H x = alpha e_1.
    const double u0 = v[0] - alpha;
    const double scale = 2.0 / (u0 * u0 + sub);
    for (int c2 = c + 1; c2 < cols; ++c2) {
      double* w = a + static_cast<size_t>(c2) * rows + c;
      double s = u0 * w[0];
      for (int i = 1; i < len; ++i) s += v[i] * w[i];
      s *= scale;
      if (s == 0.0) continue;
      w[0] -= s * u0;
      for (int i = 1; i < len; ++i) w[i] -= s * v[i];
    }
    v[0] = alpha;
    for (int i = 1; i < len; ++i) v[i] = 0.0;
  }
}

int WindowQr::Begin(const std::vector<uint64_t>& keys,
                    const std::vector<int>& sizes, int dropped, int first_dirty,
                    int num_marginalized) {
  old_keys_.swap(keys_);
  keys_ = keys;
  const int n = static_cast<int>(keys.size());
  const int old_n = static_cast<int>(old_keys_.size());
  int keep = 0;
  if (valid_ && dropped >= 0 && dropped <= old_n) {
    const int limit = std::min({first_dirty, n, old_n - dropped});
    while (keep < limit && keys[keep] == old_keys_[dropped + keep]) ++keep;
  }
  valid_ = false;
  for (int j = 0; j < keep && dropped > 0; ++j) {
    std::swap(elim_[j], elim_[j + dropped]);
  }
  // Renumber the blocks the kept eliminations refer to (their own and later
  // ones) in the new order.
  std::vector<std::pair<uint64_t, int>> index(n);
  for (int i = 0; i < n; ++i) index[i] = {keys[i], i};
  std::sort(index.begin(), index.end());
  auto renumber = [&](std::vector<int>* blocks) {
    for (int& b : *blocks) {
      const uint64_t key = old_keys_[b];
      auto it =
          std::lower_bound(index.begin(), index.end(), std::make_pair(key, -1));
      if (it == index.end() || it->first != key) return false;
      b = it->second;
    }
    return std::is_sorted(blocks->begin(), blocks->end());
  };
  for (int j = 0; j < keep; ++j) {
    Elimination& e = elim_[j];
    if (!renumber(&e.r_row.blocks) || e.r_row.blocks.front() != j ||
        (e.carried.rows > 0 && !renumber(&e.carried.blocks))) {
      keep = j;
      break;
    }
  }
  sizes_ = sizes;
  offsets_.assign(sizes_.size() + 1, 0);
  for (size_t i = 0; i < sizes_.size(); ++i) {
    offsets_[i + 1] = offsets_[i] + sizes_[i];
  }
  num_marginalized_ = num_marginalized;
  if (static_cast<int>(elim_.size()) < n) elim_.resize(n);
  num_groups_ = 0;
  if (static_cast<int>(pending_.size()) < n) pending_.resize(n);
  for (auto& p : pending_) p.clear();
  // The groups the kept eliminations carried past the kept part.
  for (int j = 0; j < keep; ++j) {
    const Group& c = elim_[j].carried;
    if (c.rows > 0 && c.blocks.front() >= keep) {
      pending_[c.blocks.front()].push_back(&c);
    }
  }
  start_ = keep;
  return keep;
}

WindowQr::Group* WindowQr::NewGroup() {
  if (num_groups_ == static_cast<int>(pool_.size())) pool_.emplace_back();
  Group* g = &pool_[num_groups_++];
  g->blocks.clear();
  g->col.clear();
  g->rows = 0;
  return g;
}

void WindowQr::AddRows(int num_blocks, const int* blocks,
                       const double* const* jacobians, const double* r, int m) {
  if (num_blocks == 0 || m == 0) return;
  // Sort the blocks (a handful) by insertion.
  int order[8];
  std::vector<int> big_order;
  int* idx = order;
  if (num_blocks > 8) {
    big_order.resize(num_blocks);
    idx = big_order.data();
  }
  for (int k = 0; k < num_blocks; ++k) {
    int p = k;
    while (p > 0 && blocks[idx[p - 1]] > blocks[k]) {
      idx[p] = idx[p - 1];
      --p;
    }
    idx[p] = k;
  }
  Group* g = NewGroup();
  int width = 0;
  g->col.push_back(0);
  for (int p = 0; p < num_blocks; ++p) {
    const int b = blocks[idx[p]];
    DCHECK(p == 0 || b != g->blocks.back());
    g->blocks.push_back(b);
    width += sizes_[b];
    g->col.push_back(width);
  }
  g->rows = m;
  g->a.resize(static_cast<size_t>(m) * (width + 1));
  for (int p = 0; p < num_blocks; ++p) {
    const int s = sizes_[g->blocks[p]];
    const double* j = jacobians[idx[p]];
    for (int q = 0; q < s; ++q) {
      double* out = &g->a[static_cast<size_t>(g->col[p] + q) * m];
      for (int i = 0; i < m; ++i) out[i] = j[i * s + q];
    }
  }
  double* out = &g->a[static_cast<size_t>(width) * m];
  for (int i = 0; i < m; ++i) out[i] = r[i];
  pending_[g->blocks.front()].push_back(g);
}

bool WindowQr::Factorize(int* bad_block, int* bad_component) {
  const int n = num_blocks();
  for (int j = start_; j < n; ++j) {
    const int sj = sizes_[j];
    const std::vector<const Group*>& groups = pending_[j];
    Elimination& e = elim_[j];
    e.carried.rows = 0;
    *bad_block = j;
    *bad_component = 0;
    if (groups.empty()) return false;
    // The blocks these rows touch, and their columns in the stack.
    cols_.clear();
    int rows = 0;
    for (const Group* g : groups) {
      cols_.insert(cols_.end(), g->blocks.begin(), g->blocks.end());
      rows += g->rows;
    }
    std::sort(cols_.begin(), cols_.end());
    cols_.erase(std::unique(cols_.begin(), cols_.end()), cols_.end());
    col_offset_.assign(cols_.size() + 1, 0);
    for (size_t c = 0; c < cols_.size(); ++c) {
      col_offset_[c + 1] = col_offset_[c] + sizes_[cols_[c]];
    }
    const int width = col_offset_.back();
    if (rows < sj) {
      *bad_component = rows;
      return false;
    }
    stack_.assign(static_cast<size_t>(rows) * (width + 1), 0.0);
    int row0 = 0;
    for (const Group* g : groups) {
      for (size_t k = 0; k < g->blocks.size(); ++k) {
        const int c = IndexOf(cols_, g->blocks[k]);
        const int s = sizes_[g->blocks[k]];
        for (int q = 0; q < s; ++q) {
          const double* in =
              &g->a[static_cast<size_t>(g->col[k] + q) * g->rows];
          double* out =
              &stack_[static_cast<size_t>(col_offset_[c] + q) * rows + row0];
          std::copy(in, in + g->rows, out);
        }
      }
      const double* in = &g->a[static_cast<size_t>(g->width()) * g->rows];
      std::copy(in, in + g->rows,
                &stack_[static_cast<size_t>(width) * rows + row0]);
      row0 += g->rows;
    }
    norms_.assign(sj, 0.0);
    for (int q = 0; q < sj; ++q) {
      const double* col = &stack_[static_cast<size_t>(q) * rows];
      double s = 0.0;
      for (int i = 0; i < rows; ++i) s += col[i] * col[i];
      norms_[q] = std::sqrt(s);
    }
    HouseholderInPlace(stack_.data(), rows, width + 1, width);
    for (int q = 0; q < sj; ++q) {
      const double d = stack_[static_cast<size_t>(q) * rows + q];
      if (!(std::abs(d) > 1e-9 * norms_[q]) || norms_[q] == 0.0) {
        *bad_component = q;
        return false;
      }
    }
    // Block row j of R, and z_j.
    Group& out = e.r_row;
    out.blocks = cols_;
    out.col = col_offset_;
    out.rows = sj;
    out.a.resize(static_cast<size_t>(sj) * (width + 1));
    for (int q = 0; q <= width; ++q) {
      const double* in = &stack_[static_cast<size_t>(q) * rows];
      std::copy(in, in + sj, &out.a[static_cast<size_t>(q) * sj]);
    }
    e.decrease = 0.0;
    for (int i = 0; i < sj; ++i) {
      const double z = out.a[static_cast<size_t>(width) * sj + i];
      e.decrease += 0.5 * z * z;
    }
    // What remains touches only the later blocks.
    const int keep = std::min(rows, width) - sj;
    if (cols_.size() > 1 && keep > 0) {
      Group& g = e.carried;
      g.blocks.assign(cols_.begin() + 1, cols_.end());
      g.col.clear();
      for (size_t c = 1; c < col_offset_.size(); ++c) {
        g.col.push_back(col_offset_[c] - sj);
      }
      g.rows = keep;
      g.a.resize(static_cast<size_t>(keep) * (width - sj + 1));
      for (int q = sj; q <= width; ++q) {
        const double* in = &stack_[static_cast<size_t>(q) * rows + sj];
        std::copy(in, in + keep, &g.a[static_cast<size_t>(q - sj) * keep]);
      }
      pending_[g.blocks.front()].push_back(&g);
    }
  }
  valid_ = true;
  return true;
}

double WindowQr::PredictedDecrease() const {
  double d = 0.0;
  for (int j = 0; j < num_blocks(); ++j) d += elim_[j].decrease;
  return d;
}

void WindowQr::Step(Eigen::VectorXd* dx) const {
  // Back-substitution R dx = -z, block row by block row from the last, in
  // plain loops: the blocks are a few values wide, where Eigen's dispatch
  // costs more than the arithmetic.
  dx->setZero(dim());
  double* x = dx->data();
  double rhs[kMaxBlockSize];
  for (int j = num_blocks() - 1; j >= 0; --j) {
    const Group& row = elim_[j].r_row;
    const int sj = sizes_[j];
    DCHECK_LE(sj, kMaxBlockSize);
    const double* a = row.a.data();  // column-major sj x (width + 1)
    const double* z = a + static_cast<size_t>(row.width()) * sj;
    for (int i = 0; i < sj; ++i) rhs[i] = -z[i];
    for (size_t k = 1; k < row.blocks.size(); ++k) {
      const int b = row.blocks[k];
      const double* xb = x + offsets_[b];
      const double* r = a + static_cast<size_t>(row.col[k]) * sj;
      for (int c = 0; c < sizes_[b]; ++c) {
        for (int i = 0; i < sj; ++i) rhs[i] -= r[c * sj + i] * xb[c];
      }
    }
    double* xj = x + offsets_[j];
    for (int i = sj - 1; i >= 0; --i) {
      double v = rhs[i];
      for (int c = i + 1; c < sj; ++c) v -= a[c * sj + i] * xj[c];
      xj[i] = v / a[i * sj + i];
    }
  }
}

Eigen::MatrixXd WindowQr::MarginalCovariance(int block) const {
  return JointMarginalCovariance({block});
}

Eigen::MatrixXd WindowQr::JointMarginalCovariance(
    const std::vector<int>& blocks) const {
  if (blocks.empty()) return Eigen::MatrixXd(0, 0);
  int first = blocks[0];
  for (int b : blocks) first = std::min(first, b);
  const int o = offsets_[first];
  const int d = dim() - o;
  // T (d x cols) becomes W = R^-T [E_b1 E_b2 ...], block by block: R^T is
  // block lower triangular, so W_l = R_ll^-T (E_l - sum_{i<l} R_il^T W_i).
  // T is stored row by row, so that the inner loops run over the columns,
  // independent of each other. (A column of block b stays zero above b.)
  int cols = 0;
  for (int b : blocks) cols += sizes_[b];
  solve_.assign(static_cast<size_t>(d) * cols, 0.0);
  double* t = solve_.data();
  auto row_of = [&](int i) { return t + static_cast<size_t>(i) * cols; };
  for (int c = 0, k = 0; k < static_cast<int>(blocks.size()); ++k) {
    for (int i = 0; i < sizes_[blocks[k]]; ++i, ++c) {
      row_of(offsets_[blocks[k]] - o + i)[c] = 1.0;
    }
  }
  // A state's or a state and its walks' few columns, unrolled.
  using Solve = void (WindowQr::*)(int, int, double*) const;
  static constexpr Solve kSolve[] = {
      &WindowQr::SolveTransposed<0>, &WindowQr::SolveTransposed<1>,
      &WindowQr::SolveTransposed<2>, &WindowQr::SolveTransposed<3>,
      &WindowQr::SolveTransposed<4>, &WindowQr::SolveTransposed<5>,
      &WindowQr::SolveTransposed<6>};
  (this->*kSolve[cols <= 6 ? cols : 0])(first, cols, t);
  // Sigma = W^T W.
  Eigen::MatrixXd sigma = Eigen::MatrixXd::Zero(cols, cols);
  for (int i = 0; i < d; ++i) {
    const double* wi = row_of(i);
    for (int y = 0; y < cols; ++y) {
      for (int x = 0; x <= y; ++x) sigma(x, y) += wi[x] * wi[y];
    }
  }
  for (int y = 0; y < cols; ++y) {
    for (int x = 0; x < y; ++x) sigma(y, x) = sigma(x, y);
  }
  return sigma;
}

template <int kCols>
void WindowQr::SolveTransposed(int first, int cols_given, double* t) const {
  const int cols = kCols > 0 ? kCols : cols_given;
  const int o = offsets_[first];
  auto row_of = [&](int i) { return t + static_cast<size_t>(i) * cols; };
  for (int l = first; l < num_blocks(); ++l) {
    const Group& row = elim_[l].r_row;
    const int sl = sizes_[l];
    const double* a = row.a.data();  // column-major sl x (width + 1)
    const int tl = offsets_[l] - o;
    for (int i = 0; i < sl; ++i) {
      double* wi = row_of(tl + i);
      for (int k = 0; k < i; ++k) {
        const double rki = a[i * sl + k];
        const double* wk = row_of(tl + k);
        for (int c = 0; c < cols; ++c) wi[c] -= rki * wk[c];
      }
      const double rii = a[i * sl + i];
      for (int c = 0; c < cols; ++c) wi[c] /= rii;
    }
    for (size_t k = 1; k < row.blocks.size(); ++k) {
      const int bi = row.blocks[k];
      const int ti = offsets_[bi] - o;
      const double* r = a + static_cast<size_t>(row.col[k]) * sl;
      for (int p = 0; p < sizes_[bi]; ++p) {
        double* out = row_of(ti + p);
        for (int q = 0; q < sl; ++q) {
          const double rpq = r[p * sl + q];
          const double* wq = row_of(tl + q);
          for (int c = 0; c < cols; ++c) out[c] -= rpq * wq[c];
        }
      }
    }
  }
}

bool WindowQr::CarriedRows(std::vector<int>* blocks, Eigen::MatrixXd* J,
                           Eigen::VectorXd* r, bool* exact_copy) const {
  blocks->clear();
  std::vector<const Group*> groups;
  for (int j = 0; j < num_marginalized_; ++j) {
    const Group& c = elim_[j].carried;
    if (c.rows > 0 && c.blocks.front() >= num_marginalized_) {
      groups.push_back(&c);
    }
  }
  *exact_copy = groups.size() == 1;
  if (groups.empty()) return false;
  int rows = 0;
  for (const Group* g : groups) {
    blocks->insert(blocks->end(), g->blocks.begin(), g->blocks.end());
    rows += g->rows;
  }
  std::sort(blocks->begin(), blocks->end());
  blocks->erase(std::unique(blocks->begin(), blocks->end()), blocks->end());
  std::vector<int> col(blocks->size() + 1, 0);
  for (size_t c = 0; c < blocks->size(); ++c) {
    col[c + 1] = col[c] + sizes_[(*blocks)[c]];
  }
  const int width = col.back();
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(rows, width + 1);
  int row0 = 0;
  for (const Group* g : groups) {
    const ConstMap ga(g->a.data(), g->rows, g->width() + 1);
    for (size_t k = 0; k < g->blocks.size(); ++k) {
      const int c = IndexOf(*blocks, g->blocks[k]);
      a.block(row0, col[c], g->rows, sizes_[g->blocks[k]]) =
          ga.middleCols(g->col[k], sizes_[g->blocks[k]]);
    }
    a.block(row0, width, g->rows, 1) = ga.col(g->width());
    row0 += g->rows;
  }
  int keep = rows;
  if (!*exact_copy) {
    HouseholderInPlace(a.data(), rows, width + 1, width);
    keep = std::min(rows, width);
  }
  *J = a.topLeftCorner(keep, width);
  *r = a.col(width).head(keep);
  return true;
}

}  // namespace fgs
