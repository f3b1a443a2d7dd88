#include "solver/block_qr.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "Eigen/QR"
#include "glog/logging.h"

namespace fgs {
namespace {

using ConstRowMajorMap =
    Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                   Eigen::RowMajor>>;
using StrideMap = Eigen::Map<Eigen::MatrixXd, 0, Eigen::OuterStride<>>;

// Householder QR, in place, of the first `size` columns of a column-major
// rows x cols matrix (leading dimension rows), the reflections applied to
// every later column: what Eigen's unblocked HouseholderQR computes (the
// same reflections, R on and above the diagonal, the essential parts below),
// without its allocations and expression overhead on these small stacks.
void HouseholderInPlace(int rows, int size, int cols, double* a) {
  for (int k = 0; k < size; ++k) {
    double* v = a + static_cast<size_t>(k) * rows;  // column k
    double tail = 0.0;
    for (int i = k + 1; i < rows; ++i) tail += v[i] * v[i];
    const double c0 = v[k];
    double tau = 0.0;
    if (tail > std::numeric_limits<double>::min()) {
      double beta = std::sqrt(c0 * c0 + tail);
      if (c0 >= 0.0) beta = -beta;
      const double scale = 1.0 / (c0 - beta);
      for (int i = k + 1; i < rows; ++i) v[i] *= scale;
      tau = (beta - c0) / beta;
      v[k] = beta;
    } else {
      for (int i = k + 1; i < rows; ++i) v[i] = 0.0;
      continue;  // H = I
    }
    // Column c -= tau v (v^T column c), v = [1, v_{k+1..}].
    for (int c = k + 1; c < cols; ++c) {
      double* w = a + static_cast<size_t>(c) * rows;
      double dot = w[k];
      for (int i = k + 1; i < rows; ++i) dot += v[i] * w[i];
      dot *= tau;
      w[k] -= dot;
      for (int i = k + 1; i < rows; ++i) w[i] -= dot * v[i];
    }
  }
}

}  // namespace

BlockQr::BlockQr(std::vector<int> block_sizes)
    : sizes_(std::move(block_sizes)),
      head_(sizes_.size(), -1),
      tail_(sizes_.size(), -1) {
  offsets_.assign(sizes_.size() + 1, 0);
  for (size_t i = 0; i < sizes_.size(); ++i) {
    offsets_[i + 1] = offsets_[i] + sizes_[i];
  }
  column_norm2_ = Eigen::VectorXd::Zero(offsets_.back());
  z_ = Eigen::VectorXd::Zero(offsets_.back());
}

int BlockQr::NewGroup(const int* blocks, int num_blocks, int rows, int width) {
  Group g;
  g.rows = rows;
  g.width = width;
  g.num_blocks = num_blocks;
  g.blocks_at = group_blocks_.size();
  group_blocks_.insert(group_blocks_.end(), blocks, blocks + num_blocks);
  g.data_at = data_.size();
  data_.resize(data_.size() + static_cast<size_t>(rows) * (width + 1), 0.0);
  groups_.push_back(g);
  return static_cast<int>(groups_.size()) - 1;
}

void BlockQr::Push(int group) {
  const int first = group_blocks_[groups_[group].blocks_at];
  if (tail_[first] < 0) {
    head_[first] = group;
  } else {
    groups_[tail_[first]].next = group;
  }
  tail_[first] = group;
}

Eigen::Map<const Eigen::MatrixXd> BlockQr::EntryMatrix(int j, int e) const {
  const Entry& entry = entries_[entry_begin_[j] + e];
  return Eigen::Map<const Eigen::MatrixXd>(&r_data_[entry.data_at], sizes_[j],
                                           sizes_[entry.block]);
}

void BlockQr::AddRows(const std::vector<int>& blocks,
                      const std::vector<const double*>& jacobians,
                      const double* r, int m) {
  CHECK_EQ(blocks.size(), jacobians.size());
  if (blocks.empty()) return;
  // The distinct blocks, ascending (a block given twice has its Jacobians
  // summed).
  int sorted[16];
  std::vector<int> sorted_heap;
  int* distinct = sorted;
  if (blocks.size() > 16) {
    sorted_heap.resize(blocks.size());
    distinct = sorted_heap.data();
  }
  std::copy(blocks.begin(), blocks.end(), distinct);
  std::sort(distinct, distinct + blocks.size());
  const int num_distinct = static_cast<int>(
      std::unique(distinct, distinct + blocks.size()) - distinct);
  int width = 0;
  for (int k = 0; k < num_distinct; ++k) width += sizes_[distinct[k]];
  const int g = NewGroup(distinct, num_distinct, m, width);
  Eigen::Map<Eigen::MatrixXd> a(&data_[groups_[g].data_at], m, width + 1);
  auto column_of = [&](int block) {
    int col = 0;
    for (int k = 0; distinct[k] != block; ++k) col += sizes_[distinct[k]];
    return col;
  };
  for (size_t k = 0; k < blocks.size(); ++k) {
    const int s = sizes_[blocks[k]];
    a.middleCols(column_of(blocks[k]), s) +=
        ConstRowMajorMap(jacobians[k], m, s);
  }
  a.col(width) = Eigen::Map<const Eigen::VectorXd>(r, m);
  for (int k = 0, col = 0; k < num_distinct; ++k) {
    const int s = sizes_[distinct[k]];
    column_norm2_.segment(offsets_[distinct[k]], s) +=
        a.middleCols(col, s).colwise().squaredNorm().transpose();
    col += s;
  }
  Push(g);
}

Status BlockQr::Factorize(const std::vector<std::string>& labels) {
  const int n = num_blocks();
  entry_begin_.assign(n + 1, 0);
  entries_.clear();
  r_data_.clear();
  std::vector<int> cols, col_offset;
  std::vector<double> work;
  Eigen::VectorXd norms;
  for (int j = 0; j < n; ++j) {
    entry_begin_[j] = static_cast<int>(entries_.size());
    const int sj = sizes_[j];
    auto undetermined = [&](int component) {
      const std::string label = j < static_cast<int>(labels.size())
                                    ? labels[j]
                                    : "block " + std::to_string(j);
      return Status::Error(
          label + " is not determined by the data and priors (component " +
          std::to_string(component + 1) + ")");
    };
    if (head_[j] < 0) return undetermined(0);
    // The blocks these rows touch, and their column offsets in the stack.
    cols.clear();
    int rows = 0;
    for (int g = head_[j]; g >= 0; g = groups_[g].next) {
      const Group& group = groups_[g];
      const int* b = &group_blocks_[group.blocks_at];
      cols.insert(cols.end(), b, b + group.num_blocks);
      rows += group.rows;
    }
    std::sort(cols.begin(), cols.end());
    cols.erase(std::unique(cols.begin(), cols.end()), cols.end());
    col_offset.assign(cols.size() + 1, 0);
    for (size_t c = 0; c < cols.size(); ++c) {
      col_offset[c + 1] = col_offset[c] + sizes_[cols[c]];
    }
    const int width = col_offset.back();
    work.assign(static_cast<size_t>(rows) * (width + 1), 0.0);
    StrideMap a(work.data(), rows, width + 1, Eigen::OuterStride<>(rows));
    int row = 0;
    for (int g = head_[j]; g >= 0; g = groups_[g].next) {
      const Group& group = groups_[g];
      const int m = group.rows;
      const double* d = &data_[group.data_at];
      const int* b = &group_blocks_[group.blocks_at];
      int c = 0;
      for (int k = 0, gc = 0; k < group.num_blocks; ++k) {
        while (cols[c] != b[k]) ++c;  // both ascending
        const int s = sizes_[b[k]];
        a.block(row, col_offset[c], m, s) = Eigen::Map<const Eigen::MatrixXd>(
            d + static_cast<size_t>(gc) * m, m, s);
        gc += s;
      }
      a.block(row, width, m, 1) = Eigen::Map<const Eigen::VectorXd>(
          d + static_cast<size_t>(group.width) * m, m);
      row += m;
    }
    head_[j] = tail_[j] = -1;
    norms = a.leftCols(sj).colwise().norm().transpose();
    if (rows < sj) return undetermined(rows);
    HouseholderInPlace(rows, std::min(rows, width), width + 1, work.data());
    for (int c = 0; c < sj; ++c) {
      if (!(std::abs(a(c, c)) > 1e-9 * norms[c]) || norms[c] == 0.0) {
        return undetermined(c);
      }
      // The stack may hold only what earlier eliminations left of this
      // column: rounding noise, if the rows saw it only in a fixed
      // combination with an earlier block. Judge against the whole column.
      if (!(std::abs(a(c, c)) >
            1e-12 * std::sqrt(column_norm2_[offsets_[j] + c]))) {
        return undetermined(c);
      }
    }
    // Block row j of R, and z_j.
    for (size_t c = 0; c < cols.size(); ++c) {
      const int s = sizes_[cols[c]];
      Entry e;
      e.block = cols[c];
      e.data_at = r_data_.size();
      r_data_.resize(r_data_.size() + static_cast<size_t>(sj) * s);
      Eigen::Map<Eigen::MatrixXd> out(&r_data_[e.data_at], sj, s);
      if (c == 0) {
        out = a.block(0, 0, sj, sj).triangularView<Eigen::Upper>();
      } else {
        out = a.block(0, col_offset[c], sj, s);
      }
      entries_.push_back(e);
    }
    z_.segment(offsets_[j], sj) = a.block(0, width, sj, 1);
    // What remains touches only the later blocks.
    const int keep = std::min(rows, width) - sj;
    if (cols.size() > 1 && keep > 0) {
      const int g = NewGroup(cols.data() + 1, static_cast<int>(cols.size()) - 1,
                             keep, width - sj);
      Eigen::Map<Eigen::MatrixXd> out(&data_[groups_[g].data_at], keep,
                                      width - sj + 1);
      out.leftCols(width - sj) =
          a.block(sj, sj, keep, width - sj).triangularView<Eigen::Upper>();
      out.col(width - sj) = a.block(sj, width, keep, 1);
      Push(g);
    }
  }
  entry_begin_[n] = static_cast<int>(entries_.size());
  factorized_ = true;
  return Status::Ok();
}

Eigen::VectorXd BlockQr::Step() const {
  CHECK(factorized_);
  Eigen::VectorXd dx = Eigen::VectorXd::Zero(dim());
  const int max_size =
      sizes_.empty() ? 0 : *std::max_element(sizes_.begin(), sizes_.end());
  Eigen::VectorXd rhs(max_size);
  for (int j = num_blocks() - 1; j >= 0; --j) {
    const int sj = sizes_[j];
    auto h = rhs.head(sj);
    h = -z_.segment(offsets_[j], sj);
    const int num_entries = entry_begin_[j + 1] - entry_begin_[j];
    for (int e = 1; e < num_entries; ++e) {
      const int i = entries_[entry_begin_[j] + e].block;
      h.noalias() -= EntryMatrix(j, e) * dx.segment(offsets_[i], sizes_[i]);
    }
    EntryMatrix(j, 0).triangularView<Eigen::Upper>().solveInPlace(h);
    dx.segment(offsets_[j], sj) = h;
  }
  return dx;
}

BlockLdlt BlockQr::ToLdlt() const {
  CHECK(factorized_);
  BlockSymmetricMatrix factor(sizes_);
  for (int j = 0; j < num_blocks(); ++j) {
    const int sj = sizes_[j];
    const auto rjj = EntryMatrix(j, 0).triangularView<Eigen::Upper>();
    const Eigen::MatrixXd rjj_inv =
        rjj.solve(Eigen::MatrixXd::Identity(sj, sj));
    factor.At(j, j) = rjj_inv * rjj_inv.transpose();  // D_j^-1
    const int num_entries = entry_begin_[j + 1] - entry_begin_[j];
    for (int e = 1; e < num_entries; ++e) {
      factor.At(entries_[entry_begin_[j] + e].block, j) =
          (rjj_inv * EntryMatrix(j, e)).transpose();  // L_ij
    }
  }
  return BlockLdlt::FromFactor(std::move(factor));
}

}  // namespace fgs
