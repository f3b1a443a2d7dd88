#include "solver/window_qr.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Core"
#include "glog/logging.h"

namespace fgs {
namespace {

using ConstMap = Eigen::Map<const Eigen::MatrixXd>;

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

void WindowQr::Reset(const std::vector<int>& block_sizes,
                     int num_marginalized) {
  sizes_ = block_sizes;
  offsets_.assign(sizes_.size() + 1, 0);
  for (size_t i = 0; i < sizes_.size(); ++i) {
    offsets_[i + 1] = offsets_[i] + sizes_[i];
  }
  num_marginalized_ = num_marginalized;
  num_groups_ = 0;
  if (pending_.size() < sizes_.size()) pending_.resize(sizes_.size());
  for (auto& p : pending_) p.clear();
  if (r_rows_.size() < sizes_.size()) r_rows_.resize(sizes_.size());
  num_carried_ = 0;
  predicted_decrease_ = 0.0;
}

WindowQr::Group* WindowQr::NewGroup() {
  if (num_groups_ == static_cast<int>(pool_.size())) pool_.emplace_back();
  Group* g = &pool_[num_groups_++];
  g->blocks.clear();
  g->col.clear();
  g->rows = 0;
  g->carried = false;
  return g;
}

void WindowQr::CopyGroup(const Group& from, Group* to) const {
  to->blocks = from.blocks;
  to->col = from.col;
  to->rows = from.rows;
  to->carried = from.carried;
  to->a.assign(from.a.begin(), from.a.begin() + static_cast<size_t>(from.rows) *
                                                    (from.width() + 1));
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
  const int index = num_groups_ - 1;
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
  pending_[g->blocks.front()].push_back(index);
}

bool WindowQr::Factorize(int* bad_block, int* bad_component) {
  predicted_decrease_ = 0.0;
  num_carried_ = 0;
  const int n = num_blocks();
  for (int j = 0; j < n; ++j) {
    const int sj = sizes_[j];
    const std::vector<int>& groups = pending_[j];
    *bad_block = j;
    *bad_component = 0;
    if (groups.empty()) return false;
    // The blocks these rows touch, and their columns in the stack.
    cols_.clear();
    int rows = 0;
    for (int gi : groups) {
      const Group& g = pool_[gi];
      cols_.insert(cols_.end(), g.blocks.begin(), g.blocks.end());
      rows += g.rows;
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
    for (int gi : groups) {
      const Group& g = pool_[gi];
      for (size_t k = 0; k < g.blocks.size(); ++k) {
        const int c = IndexOf(cols_, g.blocks[k]);
        const int s = sizes_[g.blocks[k]];
        for (int q = 0; q < s; ++q) {
          const double* in = &g.a[static_cast<size_t>(g.col[k] + q) * g.rows];
          double* out =
              &stack_[static_cast<size_t>(col_offset_[c] + q) * rows + row0];
          std::copy(in, in + g.rows, out);
        }
      }
      const double* in = &g.a[static_cast<size_t>(g.width()) * g.rows];
      std::copy(in, in + g.rows,
                &stack_[static_cast<size_t>(width) * rows + row0]);
      row0 += g.rows;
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
    Group& out = r_rows_[j];
    out.blocks = cols_;
    out.col = col_offset_;
    out.rows = sj;
    out.carried = false;
    out.a.resize(static_cast<size_t>(sj) * (width + 1));
    for (int q = 0; q <= width; ++q) {
      const double* in = &stack_[static_cast<size_t>(q) * rows];
      std::copy(in, in + sj, &out.a[static_cast<size_t>(q) * sj]);
    }
    for (int i = 0; i < sj; ++i) {
      const double z = out.a[static_cast<size_t>(width) * sj + i];
      predicted_decrease_ += 0.5 * z * z;
    }
    // What remains touches only the later blocks.
    const int keep = std::min(rows, width) - sj;
    if (cols_.size() > 1 && keep > 0) {
      Group* g = NewGroup();
      const int index = num_groups_ - 1;
      g->blocks.assign(cols_.begin() + 1, cols_.end());
      for (size_t c = 1; c < col_offset_.size(); ++c) {
        g->col.push_back(col_offset_[c] - sj);
      }
      g->rows = keep;
      g->carried = true;
      g->a.resize(static_cast<size_t>(keep) * (width - sj + 1));
      for (int q = sj; q <= width; ++q) {
        const double* in = &stack_[static_cast<size_t>(q) * rows + sj];
        std::copy(in, in + keep, &g->a[static_cast<size_t>(q - sj) * keep]);
      }
      pending_[g->blocks.front()].push_back(index);
    }
    if (j == num_marginalized_ - 1) {
      // The prior on the rest: the carried rows not yet consumed.
      for (int b = num_marginalized_; b < n; ++b) {
        for (int gi : pending_[b]) {
          if (!pool_[gi].carried) continue;
          if (num_carried_ == static_cast<int>(carried_.size())) {
            carried_.emplace_back();
          }
          CopyGroup(pool_[gi], &carried_[num_carried_++]);
        }
      }
    }
  }
  return true;
}

void WindowQr::Step(Eigen::VectorXd* dx) const {
  dx->setZero(dim());
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 16, 1> rhs;
  for (int j = num_blocks() - 1; j >= 0; --j) {
    const Group& row = r_rows_[j];
    const int sj = sizes_[j];
    const ConstMap a(row.a.data(), sj, row.width() + 1);
    rhs = -a.col(row.width());
    for (size_t k = 1; k < row.blocks.size(); ++k) {
      const int i = row.blocks[k];
      rhs.noalias() -= a.middleCols(row.col[k], sizes_[i]) *
                       dx->segment(offsets_[i], sizes_[i]);
    }
    dx->segment(offsets_[j], sj) =
        a.leftCols(sj).triangularView<Eigen::Upper>().solve(rhs);
  }
}

Eigen::MatrixXd WindowQr::MarginalCovariance(int block) const {
  const int sj = sizes_[block];
  const int o = offsets_[block];
  const int d = dim() - o;
  solve_.assign(static_cast<size_t>(d) * sj, 0.0);
  Eigen::Map<Eigen::MatrixXd> t(solve_.data(), d, sj);
  t.topRows(sj).setIdentity();
  // W = R^-T E_j by forward substitution: R^T is block lower triangular.
  for (int l = block; l < num_blocks(); ++l) {
    const Group& row = r_rows_[l];
    const int sl = sizes_[l];
    const ConstMap a(row.a.data(), sl, row.width() + 1);
    auto tl = t.middleRows(offsets_[l] - o, sl);
    a.leftCols(sl).triangularView<Eigen::Upper>().transpose().solveInPlace(tl);
    for (size_t k = 1; k < row.blocks.size(); ++k) {
      const int i = row.blocks[k];
      t.middleRows(offsets_[i] - o, sizes_[i]).noalias() -=
          a.middleCols(row.col[k], sizes_[i]).transpose() * tl;
    }
  }
  return t.transpose() * t;
}

bool WindowQr::CarriedRows(std::vector<int>* blocks, Eigen::MatrixXd* J,
                           Eigen::VectorXd* r) const {
  blocks->clear();
  if (num_carried_ == 0) return false;
  int rows = 0;
  for (int g = 0; g < num_carried_; ++g) {
    blocks->insert(blocks->end(), carried_[g].blocks.begin(),
                   carried_[g].blocks.end());
    rows += carried_[g].rows;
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
  for (int gi = 0; gi < num_carried_; ++gi) {
    const Group& g = carried_[gi];
    const ConstMap ga(g.a.data(), g.rows, g.width() + 1);
    for (size_t k = 0; k < g.blocks.size(); ++k) {
      const int c = IndexOf(*blocks, g.blocks[k]);
      a.block(row0, col[c], g.rows, sizes_[g.blocks[k]]) =
          ga.middleCols(g.col[k], sizes_[g.blocks[k]]);
    }
    a.block(row0, width, g.rows, 1) = ga.col(g.width());
    row0 += g.rows;
  }
  int keep = rows;
  if (num_carried_ > 1 || rows > width) {
    HouseholderInPlace(a.data(), rows, width + 1, width);
    keep = std::min(rows, width);
  }
  *J = a.topLeftCorner(keep, width);
  *r = a.col(width).head(keep);
  return true;
}

}  // namespace fgs
